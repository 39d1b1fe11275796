"""``bike --version`` (issue 26 item 7): the version of bike (bike_common's package version,
the same as its package.xml) and of every installed bike_* package, exit 0."""

import re
import subprocess
import sys
from pathlib import Path

from bike_common.cli import version_text


def test_bike_version_names_itself_and_its_packages():
    xml = (Path(__file__).parents[1] / "package.xml").read_text()
    want = re.search(r"<version>([^<]+)</version>", xml).group(1)
    text = version_text()
    assert text.startswith(f"bike {want}"), text
    assert "bike_bringup " in text and "bike_msgs " in text, text   # the installed workspace
    out = subprocess.run([sys.executable, "-m", "bike_common.cli", "--version"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == text, out.stdout + out.stderr
