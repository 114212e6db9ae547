"""The installed environment is consistent: `pip check` finds no conflicting or missing requirements."""
import subprocess
import sys


def test_pip_check_reports_no_conflicts():
    r = subprocess.run([sys.executable, "-m", "pip", "check"], capture_output=True, text=True)
    assert r.returncode == 0, f"pip check failed:\n{r.stdout}{r.stderr}"
