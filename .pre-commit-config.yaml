# The same checks CI runs (the README's test command), before each commit:
#   pip install pre-commit && pre-commit install
# Local hooks run the project's own ruff and mypy (from `pip install -e ".[dev]"`),
# so the versions are the ones pyproject.toml pins and nothing is downloaded.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: ruff check --fix
        language: system
        types: [python]
      - id: ruff-format
        name: ruff format
        entry: ruff format
        language: system
        types: [python]
      - id: mypy
        name: mypy (the core)
        entry: mypy
        language: system
        types: [python]
        pass_filenames: false
