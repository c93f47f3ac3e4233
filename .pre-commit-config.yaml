# pre-commit install   (then every commit runs these; `pre-commit run --all-files` runs them on the tree)
# The same checks as `make lint`, which CI (.ci/run) runs before the tests.  The hooks are `local`: they run
# the ruff and mypy installed by the `dev` extra, so the versions are those of pyproject.toml and no hook
# repository has to be fetched.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: ruff check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: ruff-format
        name: ruff format
        entry: ruff format --force-exclude
        language: system
        types_or: [python, pyi, markdown]
      # mypy needs the project's dependencies (numpy, casadi, cvxpy ...): the files are set in pyproject.toml
      - id: mypy
        name: mypy
        entry: mypy
        language: system
        types: [python]
        pass_filenames: false
