"""Output locations a command must refuse with one clear line (shared by test_bad_inputs and
test_input_validation): each makes the bad path under ``tmp`` and returns it as a string."""

from pathlib import Path


def readonly_parent(tmp: Path) -> str:
    """A new directory inside a read-only one."""
    d = tmp / "ro"
    d.mkdir()
    d.chmod(0o555)
    return str(d / "out")


def readonly_itself(tmp: Path) -> str:
    """An existing read-only directory."""
    d = tmp / "ro2"
    d.mkdir()
    d.chmod(0o555)
    return str(d)


def a_file(tmp: Path) -> str:
    """A path that is a regular file, not a directory."""
    (tmp / "afile").write_text("x")
    return str(tmp / "afile")
