"""Where compiled kernels are cached (``muscles.jit``): the user's cache folder, keyed by the
content of the project's sources, so a fresh clone or a reinstall of the same sources loads what
any checkout compiled before, and an edit anywhere selects a new folder (issue 17, bar 5)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from muscles import jit

ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.skipif(not jit.HAVE_NUMBA, reason="numba is not installed")

# One small kernel compiled (or loaded) in a fresh process from the tree at argv[1].
SCRIPT = textwrap.dedent(
    """
    import json, sys
    sys.path.insert(0, sys.argv[1])
    from muscles import jit, pennation
    assert jit.__file__.startswith(sys.argv[1]), jit.__file__
    value = pennation.pennation_angle(0.1, 0.2, 0.01, 0.9, 1.4, 0.011)
    s = pennation.pennation_angle.stats
    print(json.dumps({"path": s.cache_path, "hits": sum(s.cache_hits.values()),
                      "misses": sum(s.cache_misses.values()), "digest": jit.source_digest(), "value": value}))
    """
)


def copy_tree(dest: Path) -> Path:
    """The project's packages, as a fresh clone holds them (no ``__pycache__``)."""
    for pkg in jit.PACKAGES:
        shutil.copytree(ROOT / pkg, dest / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    return dest


def run(tree: Path, cache: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env[jit.CACHE_DIR_ENV] = str(cache)
    out = subprocess.run([sys.executable, "-c", SCRIPT, str(tree)], capture_output=True, text=True, env=env,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_a_fresh_copy_elsewhere_loads_the_kernels_another_copy_compiled(tmp_path) -> None:
    cache = tmp_path / "cache"
    first = run(copy_tree(tmp_path / "clone1"), cache)
    digest = first["digest"]
    # in the user's cache folder (not next to the sources), under the digest of the sources
    assert Path(first["path"]) == cache / "numba" / digest / "muscles"
    assert first["misses"] == 1 and first["hits"] == 0
    assert list(Path(first["path"]).glob("pennation.pennation_angle-*.nbi"))
    assert not list((tmp_path / "clone1").rglob("*.nb[ic]"))  # nothing next to the sources
    # a second clone at another path: same digest, same folder, loaded, not compiled
    second = run(copy_tree(tmp_path / "clone2"), cache)
    assert second["digest"] == digest and second["path"] == first["path"]
    assert second["hits"] == 1 and second["misses"] == 0
    assert second["value"] == first["value"]


def test_an_edit_anywhere_in_the_sources_selects_a_new_folder(tmp_path) -> None:
    tree = copy_tree(tmp_path / "clone")
    cache = tmp_path / "cache"
    before = run(tree, cache)
    assert jit.source_digest(str(tree)) == before["digest"]
    # a file no kernel is defined in (constants a kernel may read live in such files)
    with open(tree / "muscles" / "properties.py", "a") as fh:
        fh.write("\n# edited\n")
    after = run(tree, cache)
    assert after["digest"] != before["digest"] and after["path"] != before["path"]
    assert after["misses"] == 1 and after["hits"] == 0  # compiled again, not the stale machine code
    digest = after["digest"]
    (tree / "fes_bench" / "errors.py").write_text((tree / "fes_bench" / "errors.py").read_text() + "\n# edited\n")
    assert jit.source_digest(str(tree)) != digest  # the workbench's sources count too


def test_same_sources_same_digest_wherever_they_are(tmp_path) -> None:
    assert jit.source_digest(str(copy_tree(tmp_path / "a"))) == jit.source_digest(str(copy_tree(tmp_path / "b")))


def test_old_digest_folders_are_pruned(tmp_path) -> None:
    numba_dir = tmp_path / "numba"
    now = time.time()
    ages = {"current": 10 * 86400, "new1": 10, "new2": 20, "old1": 2 * 3600, "old2": 3 * 3600, "old3": 4 * 3600,
            "old4": 5 * 3600, "old5": 6 * 3600}
    for name, age in ages.items():
        (numba_dir / name).mkdir(parents=True)
        os.utime(numba_dir / name, (now - age, now - age))
    removed = jit.prune(str(numba_dir), "current", keep=4, age_s=3600)
    # the current one always stays; of the others the 4 most recently used stay, and older
    # ones go only when unused for an hour
    assert sorted(removed) == ["old3", "old4", "old5"]
    assert sorted(p.name for p in numba_dir.iterdir()) == ["current", "new1", "new2", "old1", "old2"]
    assert jit.prune(str(numba_dir), "current", keep=0, age_s=10 * 3600) == []  # nothing that old but current


def test_other_code_keeps_numba_own_cache(tmp_path, monkeypatch) -> None:
    """Only the project's kernels use the project's folder; numba's setting is left as it was."""
    import numba
    from numba.core import config

    before = config.CACHE_LOCATOR_CLASSES
    (tmp_path / "other_module.py").write_text("def f(x):\n    return x + 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    import other_module

    f = numba.njit(cache=True)(other_module.f)
    assert f.stats.cache_path == str(tmp_path / "__pycache__")
    assert config.CACHE_LOCATOR_CLASSES == before

    @jit.kernel
    def g(x):  # a kernel, but not in the project's packages: numba's own folder
        return x + 1

    assert g.stats.cache_path == str(Path(__file__).parent / "__pycache__")
    assert config.CACHE_LOCATOR_CLASSES == before
    from muscles.pennation import pennation_angle

    assert pennation_angle.stats.cache_path == os.path.join(jit.kernel_cache_dir(), "muscles")
