import re
from pathlib import Path

README = Path(__file__).parents[1] / "README.md"


def test_the_readmes_python_runs(default_pair, capsys):
    """Every ```python block of the README, run in order in one namespace."""
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.DOTALL)
    assert blocks
    namespace = {}
    for block in blocks:
        exec(compile(block, str(README), "exec"), namespace)  # noqa: S102
    out = capsys.readouterr().out.splitlines()
    assert "(100, 12) uint8" in out
    live = [[float(v) for v in line.split()] for line in out[-5:]]  # angle, taps, latency
    assert all(angle % 5 == 0 and taps >= 1 and 0 < ms < 1000 for angle, taps, ms in live)
