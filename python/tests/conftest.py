"""Fixtures: the CLI binary, synthetic meshes written as OFF, and the optional shared meshes.

The shared research meshes are read from ``WDD_TEST_MESHES`` or ``../shared/data/meshes``
beside the repository; tests that need them are skipped when they are absent.
"""

import os
import pathlib
import subprocess

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


def torus(nu, nv, R=2.0, r=0.8, jitter=0.0, seed=0):
    """A closed ``nu x nv`` torus grid, optionally with its vertices jittered."""
    u = 2 * np.pi * np.arange(nu) / nu
    v = 2 * np.pi * np.arange(nv) / nv
    uu, vv = np.meshgrid(u, v, indexing="ij")
    V = np.stack([(R + r * np.cos(vv)) * np.cos(uu), (R + r * np.cos(vv)) * np.sin(uu), r * np.sin(vv)], -1)
    V = V.reshape(-1, 3)
    if jitter:
        V = V + jitter * np.random.default_rng(seed).standard_normal(V.shape)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a = i * nv + j
    b = ((i + 1) % nu) * nv + j
    c = ((i + 1) % nu) * nv + (j + 1) % nv
    d = i * nv + (j + 1) % nv
    F = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return V, F


def write_off(path, V, F):
    with open(path, "w") as f:
        f.write(f"OFF\n{len(V)} {len(F)} 0\n")
        for p in V:
            f.write(f"{float(p[0])!r} {float(p[1])!r} {float(p[2])!r}\n")
        for t in F:
            f.write(f"3 {t[0]} {t[1]} {t[2]}\n")
    return path


@pytest.fixture(scope="session")
def wdd_bin():
    """The `wdd` binary (``WDD_BIN``, else target/release/wdd)."""
    p = pathlib.Path(os.environ.get("WDD_BIN", ROOT / "target" / "release" / "wdd"))
    if not p.exists():
        pytest.skip(f"no wdd binary at {p} (cargo build --release, or set WDD_BIN)")
    return p


@pytest.fixture
def cli(wdd_bin, tmp_path):
    """Runs the CLI in a fresh folder; returns the completed process (check=True)."""

    def run(*args, code=0, env=None):
        r = subprocess.run(
            [str(wdd_bin), *map(str, args)],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            env=None if env is None else {**os.environ, **env},
        )
        assert r.returncode == code, f"wdd {' '.join(map(str, args))}: exit {r.returncode}\n{r.stderr}"
        return r

    return run


@pytest.fixture(scope="session")
def meshes_dir():
    d = pathlib.Path(os.environ.get("WDD_TEST_MESHES", ROOT.parent / "shared" / "data" / "meshes"))
    if not (d / "classes.csv").exists():
        pytest.skip(f"the shared meshes are not at {d}")
    return d


@pytest.fixture
def collection(tmp_path):
    """A small collection folder: two tori of two shapes, two poses (jitters) each."""
    d = tmp_path / "col"
    d.mkdir()
    for name, (nu, nv, R) in {"thin": (24, 12, 2.0), "fat": (20, 14, 1.2)}.items():
        for pose in range(2):
            V, F = torus(nu, nv, R=R, jitter=0.01, seed=pose)
            write_off(d / f"{name}{pose}.off", V, F)
    return d
