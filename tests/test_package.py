"""The package as a user meets it: honest ``__all__``, no import-time side effects, package data."""

from __future__ import annotations

import importlib
import os
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

import twin

ROOT = Path(__file__).resolve().parents[1]
PUBLIC = [
    "twin",
    "twin.model",
    "twin.thermal",
    "twin.sma",
    "twin.sim",
    "twin.vision",
    "twin.io",
    "twin.run",
    "twin.records",
    "twin.envs",
    "controllers",
]


def _all_modules() -> list[str]:
    names = []
    for pkg in ("twin", "controllers"):
        mod = importlib.import_module(pkg)
        names.append(pkg)
        for info in pkgutil.walk_packages(mod.__path__, prefix=f"{pkg}."):
            names.append(info.name)
    return names


@pytest.mark.parametrize("package", PUBLIC)
def test_every_name_in_all_imports(package):
    mod = importlib.import_module(package)
    assert mod.__all__, package
    missing = [name for name in mod.__all__ if not hasattr(mod, name)]
    assert not missing, f"{package}.__all__ lists names it does not have: {missing}"


def test_star_import_of_twin_and_the_documented_entry_point():
    namespace: dict[str, object] = {}
    exec("from twin import *", namespace)
    assert "load_params" in namespace and "TwinError" in namespace
    assert twin.load_params().tube.length_m == pytest.approx(0.132)


def test_every_module_imports_and_has_an_honest_all():
    for name in _all_modules():
        mod = importlib.import_module(name)
        for item in getattr(mod, "__all__", ()):
            assert hasattr(mod, item), f"{name}.__all__: {item}"


def test_importing_everything_changes_no_process_state():
    # a fresh interpreter: importing every module must not pick a matplotlib backend, import
    # pyplot, set MUJOCO_GL, or patch MuJoCo's GL context class
    code = (
        "import os, sys, importlib, pkgutil\n"
        "os.environ.pop('MUJOCO_GL', None)\n"
        "import mujoco.rendering.classic.gl_context as g\n"
        "before = g.GLContext\n"
        "import twin, controllers\n"
        "for pkg in (twin, controllers):\n"
        "    for info in pkgutil.walk_packages(pkg.__path__, prefix=pkg.__name__ + '.'):\n"
        "        importlib.import_module(info.name)\n"
        "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'\n"
        "assert 'MUJOCO_GL' not in os.environ, 'MUJOCO_GL set'\n"
        "assert g.GLContext is before, 'GL context class patched'\n"
        "print('clean')\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "clean"


def test_plots_leave_the_matplotlib_backend_alone(tmp_path):
    code = (
        "import matplotlib\n"
        "matplotlib.use('svg')\n"
        "import numpy as np\n"
        "from twin.records.plots import plot_run\n"
        "from twin.records.log import LOG_COLUMNS\n"
        "n = 5\n"
        "log = {k: np.zeros((n, *s)) for k, s in LOG_COLUMNS.items()}\n"
        "log['t_s'] = np.arange(n) * 0.02\n"
        f"plot_run(log, __import__('pathlib').Path({str(tmp_path)!r}), 'x')\n"
        "assert matplotlib.get_backend() == 'svg', matplotlib.get_backend()\n"
        "print('svg')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "tracking.png").exists() or list(tmp_path.glob("*.png"))


def test_default_parameters_and_materials_are_package_data():
    from twin.params import DEFAULT_PARAMS_FILE, PACKAGE_DATA_DIR
    from twin.sma.material import resolve_material

    assert DEFAULT_PARAMS_FILE.is_file() and DEFAULT_PARAMS_FILE.parent == PACKAGE_DATA_DIR
    assert PACKAGE_DATA_DIR == ROOT / "twin" / "data"
    assert resolve_material("flexinol_thesis").is_file()
    assert sorted(p.name for p in (PACKAGE_DATA_DIR / "flexinol").glob("isobaric_*.txt")) == [
        "isobaric_100MPa.txt",
        "isobaric_200MPa.txt",
        "isobaric_50MPa.txt",
    ]
    text = (ROOT / "pyproject.toml").read_text()
    for pattern in ("data/*.toml", "data/materials/*.npz", "data/flexinol/*"):
        assert pattern in text, pattern


def test_bench_goals_and_the_readme_table():
    from twin.app.commands.bench import GOALS, TABLE, check_goals, markdown_table

    good = {
        "loop_real_time_factor": 25.0,
        "loop_cost_over_plain_mj_step": 1.2,
        "tracker_ms_per_pair": 3.0,
        "camera_loop_real_time_factor": 4.0,
        "hrnn_ff_ms_p99": 1.0,
        "env_steps_per_s": 1500.0,
        "step_truth_real_time_factor": 120.0,
        "step_camera_real_time_factor": 5.0,
        "step_camera_realism_real_time_factor": 4.0,
        "sweep_speedup_2_workers": 1.9,
    }
    assert check_goals(good) == []
    bad = {**good, "loop_real_time_factor": 12.0}
    missed = check_goals(bad)
    assert len(missed) == 1 and "loop_real_time_factor = 12.0, goal >= 20" in missed[0]
    assert len(check_goals({})) == len(GOALS)  # a missing key is a missed goal
    table = markdown_table(good).splitlines()
    assert len(table) == 2 + len(TABLE) and "| 25 | >= 20.0 |" in table[3]
    readme = (ROOT / "README.md").read_text()
    for key, _ in TABLE:  # the README's table is the command's table
        assert f"| `{key}` |" in readme, key
