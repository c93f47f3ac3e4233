"""Sub-commands of the ``verimpc`` CLI.  Each command is a factory returning
``(configure(parser), run(args) -> int)``, registered with :func:`verimpc.cli.register`.
Heavy imports happen inside ``run`` so ``verimpc --help`` stays fast."""

from __future__ import annotations

from .cli import register


# ---------------------------------------------------------------------------- verimpc check
@register("check", "run the executable checks of the paper's claims (proofs_checks) and write results/checks.{json,md}")
def _check_command():
    def configure(p):
        p.add_argument("--quick", action="store_true", help="small sample sizes (the whole run takes a few minutes)")
        p.add_argument("--only", action="append", metavar="NAME", default=None,
                       help="run only this check (repeatable, or comma-separated); see --list")
        p.add_argument("--seed", type=int, default=0, help="seed passed to every check (default 0)")
        p.add_argument("--n", type=int, default=None, metavar="N",
                       help="sample count for the checks that take one (overrides their quick/full default)")
        p.add_argument("--out", default="results", metavar="DIR", help="output directory (default: results)")
        p.add_argument("--list", action="store_true", help="list the registered checks and exit")

    def run(args) -> int:
        import sys  # noqa: PLC0415
        import time  # noqa: PLC0415

        from proofs_checks import exit_code, format_table, registry, run_checks, write_results  # noqa: PLC0415
        from proofs_checks.runner import status_label  # noqa: PLC0415

        REGISTRY = registry.REGISTRY

        if args.list:
            for spec in REGISTRY:
                print(f"{spec.name:28s} {spec.equation:18s} {spec.claim}" + ("" if spec.gating else "  [non-gating]"))
            return 0
        names = None
        if args.only:
            names = [x.strip() for item in args.only for x in item.split(",") if x.strip()]
            known = {s.name for s in REGISTRY}
            unknown = [x for x in names if x not in known]
            if unknown:
                print(f"unknown check(s): {', '.join(unknown)}; known: {', '.join(sorted(known))}", file=sys.stderr)
                return 2
        if args.n is not None and args.n < 1:
            print("--n must be a positive integer", file=sys.stderr)
            return 2
        total = len(names) if names is not None else len(REGISTRY)
        done = [0]
        start = time.perf_counter()

        def report(res) -> None:
            done[0] += 1
            print(f"[{done[0]}/{total}] {res.name}: {status_label(res)} ({res.wall_time:.1f} s)", flush=True)

        results = run_checks(names, quick=args.quick, seed=args.seed, n=args.n,
                             progress=sys.stderr.isatty(), on_result=report)
        print()
        print(format_table(results))
        meta = {"quick": args.quick, "seed": args.seed, "n": args.n, "total_time_s": round(time.perf_counter() - start, 1)}
        jpath, mpath = write_results(results, args.out, meta)
        print(f"wrote {jpath} and {mpath}")
        return exit_code(results)

    return configure, run
