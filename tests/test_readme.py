import re
from pathlib import Path

import pandas as pd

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


REPORTS = README.parent / "reports"
NUMBER = r"[-+]?\d+(?:\.\d+)?"


def _shown(cell: str) -> list[tuple[float, float]]:
    """The numbers of a README cell, each with the half-unit of its last shown digit."""
    return [(float(x), 0.5 * 10.0 ** -len(x.partition(".")[2])) for x in re.findall(NUMBER, cell)]


def _row(label: str) -> list[str]:
    line = next(line for line in README.read_text().splitlines() if line.startswith(f"| {label} |"))
    return [cell.strip() for cell in line.strip("|").split("|")]


def _assert_shows(cell: str, values: list[float]):
    shown = _shown(cell)
    assert len(shown) == len(values), cell
    for (number, half_unit), value in zip(shown, values, strict=True):
        assert abs(number - value) <= half_unit + 1e-9, (cell, value)


def test_the_readmes_results_are_the_committed_reports():
    """README's table of results beside the paper's, as `reports/reference/` and
    `reports/runs1000/` have them (rounded as shown): the numbers are transcribed, so this is
    what keeps them the committed code's."""
    rows = {"Figure 5, active, beta = 0": ("active", 0.0),
            "Figure 5, active, beta = 0.5": ("active", 0.5),
            "Figure 5, active, beta = 0.99": ("active", 0.99),
            "Figure 7, weighted prior, best angle": ("weighted_prior", None),
            "Figure 8, weighted posterior, best angle": ("weighted_posterior", None)}  # fmt: skip
    for column, report in ((2, "reference"), (3, "runs1000")):
        lost = pd.read_csv(REPORTS / report / "lost.csv").set_index(["strategy", "threshold"])
        paper = pd.read_csv(REPORTS / report / "paper.csv")
        for label, (strategy, threshold) in rows.items():
            best = threshold is None  # the strategy's best, where paper.csv puts it
            if best:
                threshold = float(paper[paper.strategy == strategy].threshold.iloc[0])
            found = lost.loc[(strategy, threshold)]
            values = [found.angle_error_deg, found.position_error_mm, found.taps]
            _assert_shows(_row(label)[column], values + [threshold] * best)
        cell = _row("decisions lost off the band, active, beta 0 / 0.5 / 0.99")[column]
        _assert_shows(cell, [100 * lost.loc[("active", t)].lost for t in (0.0, 0.5, 0.99)])


def test_the_readmes_verdicts_are_the_committed_reports():
    """README's table of angle differences at three thresholds, as `reports/reference/`'s
    Bayesian comparison has them."""
    bayes = pd.read_csv(REPORTS / "reference" / "bayes_angle_error_deg.csv")
    names = {"active": "active", "weighted_prior": "weighted prior",
             "weighted_posterior": "weighted posterior"}  # fmt: skip
    verdicts = {"a lower": "{a} lower", "b lower": "{b} lower", "equivalent": "equivalent",
                "undecided": "undecided",
                "no verdict: not converged": "no verdict (not converged)",
                "no verdict: the model does not fit": "no verdict (does not fit)"}  # fmt: skip
    lines = [line for line in README.read_text().splitlines()
             if re.match(r"\| (active|weighted prior) - weighted", line)]  # fmt: skip
    assert len(lines) == 9
    for line in lines:
        pair, threshold, cell = (c.strip() for c in line.strip("|").split("|"))
        a, b = ({v: k for k, v in names.items()}[n] for n in pair.split(" - "))
        row = bayes[(bayes.a == a) & (bayes.b == b) & (bayes.threshold == float(threshold))]
        row = row.iloc[0]
        numbers, verdict = cell.split(";")
        _assert_shows(numbers, [row.difference, row.hdi_low, row.hdi_high])
        assert verdict.strip() == verdicts[row.verdict].format(a=names[a], b=names[b]), line
