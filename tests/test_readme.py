"""Every code block of README.md runs as written, in order, in one fresh directory outside the checkout.

* A ```python block runs as its own script (``python block.py``): it must be complete, imports included.
* A ```sh block runs line by line in bash.  Two lines are not run here: the install half of
  ``python3 -m pip install ... && COMMAND`` (CI has installed the package that way already; COMMAND runs),
  and the test command itself (this test is part of it).
* A ```text block right after either is the output it prints.  It is compared token by token: words
  exactly, numbers to one unit of the last printed digit of either side (a last digit that rounds the other
  way on another machine passes, and so does a number printed to one digit fewer where its error bound
  crossed a decade: linexport prints no digit below a result's bound, :mod:`linexport.display`), and ``…``
  stands for any one token or any part of one (timings).
* Every block runs twice in the same folder, as a user re-running the README would: a block that wrote or
  changed a file there runs again and must succeed and print the same (a block that wrote nothing meets the
  same folder the second time, so its first run says it all).

The README's own words say how long things take; the timings in its tables come from ``linexport bench``.
"""

import os
import pathlib
import re
import subprocess
import sys

import pytest

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"
FENCE = re.compile(r"^```(\w*)\n(.*?)^```\s*$", re.S | re.M)
NUMBER = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")
INSTALL = re.compile(r"^python3 -m pip install \S+( \S+)* && ")


def blocks():
    """(language, code, expected output or None, line number) for every python and sh block."""
    text = README.read_text()
    found = [(m.group(1), m.group(2), text.count("\n", 0, m.start()) + 1) for m in FENCE.finditer(text)]
    out = []
    for i, (lang, body, line) in enumerate(found):
        if lang in ("python", "sh"):
            expected = found[i + 1][1] if i + 1 < len(found) and found[i + 1][0] == "text" else None
            out.append((lang, body, expected, line))
    return out


def _unit(token: str) -> float:
    """One unit of the last printed digit of a number token."""
    mantissa, _, exponent = token.lower().partition("e")
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    return 10.0 ** (-decimals + (int(exponent) if exponent else 0))


def same_token(expected: str, actual: str) -> bool:
    if expected == actual:
        return True
    if "…" in expected:
        pattern = "".join(r"\S*" if part == "…" else re.escape(part) for part in re.split("(…)", expected))
        return re.fullmatch(pattern, actual) is not None
    e_nums, a_nums = NUMBER.findall(expected), NUMBER.findall(actual)
    if not e_nums or NUMBER.sub("#", expected) != NUMBER.sub("#", actual) or len(e_nums) != len(a_nums):
        return False
    return all(abs(float(a) - float(e)) <= max(_unit(e), _unit(a)) * (1 + 1e-9) for e, a in zip(e_nums, a_nums))


def compare(expected: str, actual: str, where: str) -> None:
    exp, act = expected.split(), actual.split()
    for i, (e, a) in enumerate(zip(exp, act)):
        if not same_token(e, a):
            context = " ".join(act[max(0, i - 8): i + 8])
            pytest.fail(f"{where}: README shows {e!r}, the program printed {a!r} (token {i}) in: ... {context} ...")
    assert len(exp) == len(act), f"{where}: README shows {len(exp)} tokens, the program printed {len(act)}"


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("readme")  # outside the checkout: nothing is imported from the source tree


def run(cmd, cwd, what):
    env = {**os.environ, "MPLBACKEND": "Agg", "PATH": os.path.dirname(sys.executable) + os.pathsep
           + os.environ.get("PATH", "")}
    env.pop("PYTHONPATH", None)
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, f"{what} failed ({proc.returncode}):\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"
    return proc.stdout


def shell_lines(body):
    for line in body.splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        if INSTALL.match(line):
            line = INSTALL.sub("", line)
            if line == "pytest" or line.startswith("pytest "):
                continue  # the test command: it is what runs this test
        yield line


BLOCKS = blocks()


def test_readme_has_blocks():
    langs = [b[0] for b in BLOCKS]
    assert langs.count("python") >= 4 and langs.count("sh") >= 4


def folder_state(folder):
    """{relative path: (size, mtime_ns)} of every file below ``folder``."""
    return {str(f.relative_to(folder)): (f.stat().st_size, f.stat().st_mtime_ns)
            for f in folder.rglob("*") if f.is_file()}


def run_block(workdir, lang, body, line, where):
    if lang == "python":
        script = workdir / f"block_{line}.py"
        script.write_text(body)
        return run([sys.executable, script.name], workdir, where)
    return "".join(run(["bash", "-e", "-o", "pipefail", "-c", cmd], workdir, f"{where}: {cmd}")
                   for cmd in shell_lines(body))


@pytest.mark.parametrize("lang, body, expected, line", BLOCKS, ids=[f"line{b[3]}" for b in BLOCKS])
def test_readme_block(workdir, lang, body, expected, line):
    where = f"README.md line {line}"
    before = folder_state(workdir)
    out = run_block(workdir, lang, body, line, where)
    if expected is not None:
        compare(expected, out, where)
    script = f"block_{line}.py"
    changed = {k for k, v in folder_state(workdir).items() if before.get(k) != v and k != script}
    if changed:  # run it again in the folder it left: it must not trip over its own files
        again = run_block(workdir, lang, body, line, f"{where} (second run; it wrote {', '.join(sorted(changed))})")
        if expected is not None:
            compare(expected, again, f"{where} (second run)")
