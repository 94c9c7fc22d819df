"""README.md's examples work as pasted: every ```python block runs in this interpreter,
every ```c block compiles with the project's warning flags by the compile line of the
```sh block after it, and runs. A line ``# prints: TEXT`` (Python) or
``/* prints: TEXT */`` (C) in an example is a line its output must contain; every C
example has one. ```sh blocks are not run.

Without a C compiler the C examples are skipped, unless ANGLESTATE_REQUIRE_CC=1.
"""

import re
import shlex
import subprocess
import sys

import pytest
from cbuild import REPO, compiler

README = REPO / "README.md"
WARNING_FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wconversion", "-Wdouble-promotion", "-Werror"]
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)
PRINTS = re.compile(r"(?:#|/\*) prints: (.*?)(?: \*/)?$", re.M)


def _blocks():
    """[(language, text, line number)] of the README's fenced blocks, in order."""
    text = README.read_text(encoding="utf-8")
    return [(m.group(1), m.group(2), text.count("\n", 0, m.start()) + 1) for m in FENCE.finditer(text)]


BLOCKS = _blocks()


def _examples(language):
    return [pytest.param(index, id=f"line{line}") for index, (lang, _, line) in enumerate(BLOCKS) if lang == language]


def _expect_printed(source, stdout):
    expected = PRINTS.findall(source)
    lines = [line.strip() for line in stdout.splitlines()]
    for text in expected:
        assert text.strip() in lines, f"expected the line {text!r} in the output:\n{stdout}"


def test_the_readme_has_python_and_c_examples():
    languages = [language for language, _, _ in BLOCKS]
    assert languages.count("python") >= 2 and languages.count("c") >= 2
    # a shell command is an sh block (not run); a block without a language is a diagram
    assert set(languages) <= {"python", "c", "sh", ""}, set(languages)
    # the API examples say what they print, so running them checks their numbers
    with_prints = [language for language, text, _ in BLOCKS if PRINTS.search(text)]
    assert with_prints.count("python") >= 2
    for language, text, line in BLOCKS:
        if language == "c":
            assert PRINTS.search(text), f"README.md:{line}: the C example states no '/* prints: */' line"


@pytest.mark.parametrize("index", _examples("python"))
def test_python_example_runs(index, tmp_path):
    _, source, line = BLOCKS[index]
    result = subprocess.run([sys.executable, "-c", source], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, f"README.md:{line}:\n{result.stderr}"
    _expect_printed(source, result.stdout)


def _compile_line(index):
    """The `cc ...` command of the ```sh block right after C block ``index``, and the name of
    the .c file it compiles (the example's own file)."""
    after = BLOCKS[index + 1] if index + 1 < len(BLOCKS) else None
    line = BLOCKS[index][2]
    assert after and after[0] == "sh", f"README.md:{line}: a C example needs its compile line in a ```sh block after it"
    command = next((c for c in after[1].splitlines() if c.startswith("cc ")), None)
    assert command, f"README.md:{after[2]}: no line starting with 'cc '"
    sources = [word for word in shlex.split(command) if word.endswith(".c") and "*" not in word and "/" not in word]
    assert len(sources) == 1, f"README.md:{after[2]}: expected one example .c file in {command!r}"
    return command, sources[0]


@pytest.mark.parametrize("index", _examples("c"))
def test_c_example_compiles_with_the_warning_flags_and_runs(index, tmp_path):
    _, source, line = BLOCKS[index]
    command, name = _compile_line(index)
    cc = compiler()
    # the command as pasted, from a folder that looks like the repository's root
    for folder in ("generated", "runtime"):
        (tmp_path / folder).symlink_to(REPO / folder, target_is_directory=True)
    (tmp_path / name).write_text(source, encoding="utf-8")
    words = shlex.split(command.split("&&")[0])
    assert words[0] == "cc"
    build = [cc, *WARNING_FLAGS, *words[1:]]
    result = subprocess.run(
        " ".join(shlex.quote(w) if "*" not in w else w for w in build),
        shell=True,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, f"README.md:{line}: {' '.join(build)}\n{result.stderr}"
    run = command.split("&&", 1)[1].strip() if "&&" in command else None
    assert run and run.startswith("./"), f"README.md:{line}: the compile line should run the program (&& ./name)"
    result = subprocess.run(run, shell=True, cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, f"README.md:{line}: {run} exited {result.returncode}\n{result.stderr}"
    _expect_printed(source, result.stdout)
