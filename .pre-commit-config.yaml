# pre-commit install   (then every commit runs these; `pre-commit run --all-files` runs them on the tree)
# The same checks as `make lint`, which CI (.ci/run) runs before the tests.
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.7
    hooks:
      - id: ruff
      - id: ruff-format
  - repo: local
    hooks:
      # mypy needs the project's dependencies (numpy, casadi, cvxpy ...): run the one installed in the venv
      - id: mypy
        name: mypy
        entry: mypy
        language: system
        types: [python]
        pass_filenames: false
        files: ^(verimpc|proofs_checks)/
