"""The README's quickstart runs as written and says what it claims."""

import pathlib
import re

import numpy as np
import pytest


@pytest.mark.slow  # about 40 s from an empty compilation cache
def test_quickstart_runs_and_the_floor_carries_the_weight(capsys):
    readme = (pathlib.Path(__file__).parents[1] / "README.md").read_text()
    code = re.search(r"## Quick start\n\n```python\n(.*?)```", readme, re.S).group(1)
    code = code.replace("progress=True", "progress=False")
    ns = {}
    exec(compile(code, "README.md", "exec"), ns)
    weight = float(ns["parts"].mass.sum()) * 9.81
    load = -float(np.mean(ns["res"].records[-20:]))
    assert abs(load / weight - 1) < 0.05
    grads = capsys.readouterr().out.strip().splitlines()[-1]
    assert "nan" not in grads and "inf" not in grads
