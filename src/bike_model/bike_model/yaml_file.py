"""Reading a YAML configuration file, the one way every config module does it: a file that
cannot be read or is not YAML raises the module's own error type with a one-line message that
names the path."""

from __future__ import annotations

from pathlib import Path


def read_yaml(path: str | Path, error: type[Exception] = ValueError):
    """The content of the YAML file ``path`` (None for an empty file).

    Raises ``error("<path>: cannot read: <reason>")`` when the file cannot be read and
    ``error("<path>: invalid YAML: <parser message on one line>")`` when it is not YAML."""
    import yaml

    try:
        text = Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise error(f"{path}: cannot read: not a UTF-8 text file") from None
    except OSError as exc:
        raise error(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise error(f"{path}: invalid YAML: {' '.join(str(exc).split())}") from None
