# The lint step of CI (.ci/run) before each commit, with the tools of the project's own
# .venv (bash .ci/setup), so that their versions and settings are CI's. Install the git hook
# with `.venv/bin/pre-commit install`; check everything with
# `.venv/bin/pre-commit run --all-files`.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: .venv/bin/ruff check --force-exclude
        language: system
        types_or: [python, pyi]
        require_serial: true
      - id: ruff-format
        name: ruff format
        # formats the files in place: the commit stops, and the formatted files are to be added
        entry: .venv/bin/ruff format --force-exclude
        language: system
        types_or: [python, pyi]
        require_serial: true
      - id: mypy
        name: mypy
        # the whole package ([tool.mypy] packages), not the changed files alone: a change
        # can break the types of the modules that use it
        entry: .venv/bin/mypy
        language: system
        files: ^(chaints/.*\.pyi?|pyproject\.toml)$
        pass_filenames: false
        require_serial: true
