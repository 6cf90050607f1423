"""docs/modelling.md, run as a reader would: its files written, its Python run in order in one
namespace, its commands run, all in an empty directory."""

import re
import shlex
import sys
from pathlib import Path

import pandas as pd

from palpate.cli import main

MODELLING = Path(__file__).parents[1] / "docs" / "modelling.md"


def test_the_modelling_tutorial_runs(default_pair, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    blocks = re.findall(r"```(python|console)\n(.*?)```", MODELLING.read_text(), flags=re.DOTALL)
    assert [kind for kind, _ in blocks] == ["python"] * 2 + ["console"] * 2 + ["python"] * 2
    namespace = {}
    for kind, block in blocks:
        first = block.splitlines()[0]
        if first.startswith("# file: "):
            (tmp_path / first.removeprefix("# file: ")).write_text(block)
        elif kind == "python":
            exec(compile(block, str(MODELLING), "exec"), namespace)  # noqa: S102
        else:
            for line in block.splitlines():
                assert line.startswith("$ palpate "), line
                assert main(shlex.split(line)[2:]) == 0, line
    out = capsys.readouterr().out
    gap = float(re.search(r"student:StudentT: largest difference from enumeration (\S+)", out)[1])
    assert gap <= 1e-5
    table = pd.read_csv(tmp_path / "compare" / "likelihoods.csv", index_col=0)
    assert list(table.index) == ["histogram", "student:StudentT"]
    assert (tmp_path / "student-report" / "index.md").is_file()
    assert "{'loc': (4, 3, 12), 'scale': (4, 3, 12)}" in out
    assert namespace["strategy"].class_prior is namespace["prior"]
    assert (tmp_path / "near-the-edge.npz").is_file()
    sys.modules.pop("student", None)
