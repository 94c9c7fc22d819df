"""The cache of `anglestate generate` (derive/cache.py): warm runs give the same bytes,
entries that do not verify are ignored and rewritten, every input is in a key, and
`--check` still finds a stale file when everything comes from the cache. Every test here
uses a cache folder of its own (ANGLESTATE_CACHE_DIR), never the user's."""

import dataclasses
import json
import os
import shutil
import subprocess
import sys

import pytest

from anglestate.derive import cache, codegen, derivation, generate

MODULES = len(derivation.modules())
"""How many modules the registry generates."""


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cache")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv(cache.ENVIRONMENT_VARIABLE, str(folder))
        yield folder


@pytest.fixture(scope="module")
def cold(cache_dir, repo_root):
    """The files of a cold run (it fills cache_dir), checked against generated/."""
    details = {}
    files = generate.generate(details=details)
    assert details == {"cache": "miss", "modules": MODULES, "modules rendered": MODULES}
    assert codegen.stale_diff(files, repo_root / "generated") == ""
    return files


@pytest.fixture(scope="module")
def repo_root():
    from conftest import REPO

    return REPO


def _generate(**options):
    details = {}
    files = generate.generate(details=details, **options)
    return files, details


def _entries(cache_dir, kind):
    return sorted((cache_dir / "generate").glob(f"{kind}-*.json"))


def _drop_run_entries(cache_dir):
    for entry in _entries(cache_dir, "run"):
        entry.unlink()


def test_the_cache_lives_where_it_is_told(cache_dir, monkeypatch, tmp_path):
    assert cache.cache_root() == cache_dir
    monkeypatch.delenv(cache.ENVIRONMENT_VARIABLE)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert cache.cache_root() == tmp_path / "anglestate"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache.cache_root() == tmp_path / "home" / ".cache" / "anglestate"


def test_a_warm_run_gives_the_same_bytes_without_sympy(cold, cache_dir):
    assert _generate() == (cold, {"cache": "hit"})
    code = (
        "import sys; from anglestate.derive import generate; details = {}; generate.generate(details=details); "
        "print(details['cache'], 'sympy' in sys.modules, 'jinja2' in sys.modules)"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.split() == ["hit", "False", "False"]


def test_module_entries_serve_a_run_whose_key_changed(cold, cache_dir):
    _drop_run_entries(cache_dir)
    assert _generate(jobs=1) == (cold, {"cache": "miss", "modules": MODULES, "modules rendered": 0})
    assert len(_entries(cache_dir, "run")) == 1  # written again


def test_code_older_than_its_files_stores_nothing(cold, cache_dir, monkeypatch):
    """A long session that imported derive/ before an edit must not store the old code's
    output under the edited files' key."""
    _drop_run_entries(cache_dir)
    monkeypatch.setattr(cache, "SOURCES_AT_IMPORT", [[("printers.py", "0" * 64)], []])
    assert _generate() == (cold, {"cache": "miss", "modules": MODULES, "modules rendered": 0})
    assert _entries(cache_dir, "run") == []
    monkeypatch.undo()
    assert _generate() == (cold, {"cache": "miss", "modules": MODULES, "modules rendered": 0})
    assert len(_entries(cache_dir, "run")) == 1


def test_corrupt_truncated_and_foreign_entries_are_ignored_and_rewritten(cold, cache_dir):
    run_entry = _entries(cache_dir, "run")[0]
    run_entry.write_text(run_entry.read_text()[:1000])  # truncated
    assert _generate() == (cold, {"cache": "miss", "modules": MODULES, "modules rendered": 0})
    assert _generate() == (cold, {"cache": "hit"})  # rewritten

    first, second, third, fourth = _entries(cache_dir, "module")[:4]  # the other entries stay sound
    first.write_bytes(first.read_bytes()[:-10])  # truncated
    entry = json.loads(second.read_text())
    path = sorted(entry["files"])[0]
    entry["files"][path] = entry["files"][path].replace("(", "[", 1)  # tampered, digest left as it was
    second.write_text(json.dumps(entry))
    shutil.copyfile(third, fourth)  # a foreign entry: another module's, under this key
    for corrupt_run_entry in _entries(cache_dir, "run"):
        corrupt_run_entry.write_text("{}")
    assert _generate(jobs=2) == (cold, {"cache": "miss", "modules": MODULES, "modules rendered": 3})
    _drop_run_entries(cache_dir)
    assert _generate() == (cold, {"cache": "miss", "modules": MODULES, "modules rendered": 0})  # rewritten
    assert not list((cache_dir / "generate").glob("*.tmp"))


def test_an_unwritable_cache_costs_only_speed(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")  # a file where the cache folder should be: nothing can be made there
    assert cache.write("run", "0" * 64, {"a": "b"}, root=blocker) is False
    assert cache.read("run", "0" * 64, root=blocker) is None
    assert cache.write("run", "0" * 64, {"a": "b"}, root=tmp_path / "cache") is True
    assert cache.read("run", "0" * 64, root=tmp_path / "cache") == {"a": "b"}
    assert cache.read("run", "1" * 64, root=tmp_path / "cache") is None


def test_the_run_key_covers_derive_templates_and_new_files(tmp_path):
    derive = shutil.copytree(cache.DERIVE_ROOT, tmp_path / "derive", ignore=shutil.ignore_patterns("__pycache__"))
    templates = shutil.copytree(cache._templates_root(), tmp_path / "templates")
    key = cache.run_key(derive, templates)
    assert key == cache.run_key()  # content, not location
    for path in (templates / "c" / "kernel.jinja", derive / "printers.py", derive / "triangulation.py"):
        original = path.read_bytes()
        path.write_bytes(original + b"\n")
        assert cache.run_key(derive, templates) != key, path
        path.write_bytes(original)
    assert cache.run_key(derive, templates) == key
    (derive / "new_model.py").write_text("")
    assert cache.run_key(derive, templates) != key


def test_module_keys_follow_content_generator_and_templates(tmp_path, monkeypatch):
    modules = derivation.modules()
    constants = {"answer": 42}
    keys = cache.module_keys(modules, constants)
    assert None not in keys and len(set(keys)) == len(keys)
    assert cache.module_keys(derivation.modules(), constants) == keys  # derived again: same content
    changed = list(modules)
    changed[2] = dataclasses.replace(modules[2], doc=modules[2].doc + " ")
    assert cache.module_keys(changed, constants) == keys[:2] + [cache.module_keys(changed, constants)[2]] + keys[3:]
    assert cache.module_keys(changed, constants)[2] != keys[2]
    spec = modules[3].specs[0]
    output = dataclasses.replace(spec.outputs[0], expressions=spec.outputs[0].expressions[::-1])
    changed[3] = dataclasses.replace(
        modules[3], specs=(dataclasses.replace(spec, outputs=(output,) + spec.outputs[1:]),)
    )
    assert cache.module_keys(changed, constants)[3] != keys[3]
    assert all(a != b for a, b in zip(cache.module_keys(modules, {"answer": 43}), keys))

    templates = shutil.copytree(cache._templates_root(), tmp_path / "templates")
    (templates / "py" / "module.py.jinja").write_text("{{ module.name }}\n")
    monkeypatch.setattr(cache, "_templates_root", lambda: templates)
    assert all(a != b for a, b in zip(cache.module_keys(modules, constants), keys))
    monkeypatch.undo()

    derive = shutil.copytree(cache.DERIVE_ROOT, tmp_path / "derive", ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(cache, "DERIVE_ROOT", derive)
    assert {name for name, _ in cache.generator_sources()} >= {"codegen.py", "printers.py", "in_place.py"}
    assert "derivation.py" not in {name for name, _ in cache.generator_sources()}
    (derive / "in_place.py").write_text((derive / "in_place.py").read_text() + "\n")
    assert all(a != b for a, b in zip(cache.module_keys(modules, constants), keys))


def test_check_finds_a_stale_file_with_a_warm_cache(cold, cache_dir, repo_root, tmp_path):
    copy = shutil.copytree(
        repo_root / "generated", tmp_path / "generated", ignore=shutil.ignore_patterns("__pycache__")
    )
    target = copy / "py" / "omniwheel.py"
    original = target.read_text()
    target.write_text(original.replace(" * ", " / ", 1))
    assert target.read_text() != original
    generate.generate()  # warm
    details = {}
    diff, _, _ = generate.run(copy, check=True, details=details)
    assert details == {"cache": "hit"} and "--- py/omniwheel.py (on disk)" in diff
    result = subprocess.run(
        [sys.executable, "-m", "anglestate.cli", "generate", "--check", "--output", str(copy)],
        capture_output=True,
        text=True,
        env=dict(os.environ),
    )
    assert result.returncode == 1 and "--- py/omniwheel.py (on disk)" in result.stdout


def test_concurrent_writers_leave_whole_entries(tmp_path):
    import threading

    files = {f"f{i}": "x" * 20000 for i in range(20)}
    key, seen, stop = "2" * 64, [], threading.Event()

    def writer():
        for _ in range(20):
            assert cache.write("module", key, files, root=tmp_path)

    def reader():
        while not stop.is_set():
            seen.append(cache.read("module", key, root=tmp_path))

    threads = [threading.Thread(target=writer) for _ in range(3)]
    watcher = threading.Thread(target=reader)
    watcher.start()
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    stop.set()
    watcher.join()
    assert all(entry in (None, files) for entry in seen)
    assert cache.read("module", key, root=tmp_path) == files
    assert [p.name for p in (tmp_path / "generate").iterdir()] == [f"module-{key}.json"]


def test_old_entries_are_pruned(tmp_path):
    for k in range(cache.KEEP["run"] + 5):
        cache.write("run", f"{k:064x}", {"k": str(k)}, root=tmp_path)
    assert len(list((tmp_path / "generate").glob("run-*.json"))) == cache.KEEP["run"]
