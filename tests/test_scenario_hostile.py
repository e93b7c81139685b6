"""The loader survives anything a file can hold (issue 8, class 4): every failure is one
ScenarioError line naming file, key (or line) and value, in bounded time; `check` exits 2."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from reference import ROOT, SCENARIOS

from blf_pin.cli import main
from blf_pin.exceptions import ModelError, ScenarioError
from blf_pin.safe_yaml import MAX_DEPTH, MAX_FILE_BYTES, MAX_NODES, parse_yaml, read_text
from blf_pin.scenario import load_scenario, scenario_from_dict
from blf_pin.text import one_line, show

CASE2 = (SCENARIOS / "paper_case2.yaml").read_text().replace("../urdf/", f"{ROOT / 'urdf'}/")


def _edit(old: str, new: str) -> str:
    assert old in CASE2
    return CASE2.replace(old, new, 1)


BOMB = "".join(f"{c}: &{c} [{', '.join([f'*{p}'] * 10) if p else ', '.join(['x'] * 10)}]\n"
               for p, c in zip([""] + list("abcdefgh"), "abcdefghi"))  # *i expands to 10^9 scalars

CASES = {
    # alias bombs and recursion
    "alias_bomb": (BOMB + "name: *i\n", f"more than {MAX_NODES} values"),
    "alias_bomb_in_a_value": (_edit("duration: 20.0", "duration: [&a [x, x, x, x, x, x, x, x, x, x], "
                                    + ", ".join(["*a"] * 3000) + "]"), f"more than {MAX_NODES} values"),
    "recursive_alias_list": ("a: &a [1, *a]\n", "refers to its own anchor"),
    "recursive_alias_map": (_edit("duration: 20.0", "duration: &d {x: *d}"), "refers to its own anchor"),
    "deep_lists": ("a: " + "[" * 900 + "]" * 900 + "\n", f"nested deeper than {MAX_DEPTH} levels"),
    "deep_maps": ("a: " + "{a: " * 900 + "1" + "}" * 900 + "\n", f"nested deeper than {MAX_DEPTH} levels"),
    "deep_block": ("".join("  " * i + f"k{i}:\n" for i in range(200)), f"nested deeper than {MAX_DEPTH} levels"),
    # numbers
    "overflowing_steps": (_edit("duration: 20.0", "duration: 1e300").replace("dt: 0.001", "dt: 1e-10"),
                          "duration: duration / dt = inf steps"),
    "tiny_dt": (_edit("dt: 0.001", "dt: 1e-300"), "duration: duration / dt = 2e+301 steps"),
    "integer_beyond_the_int_string_limit": (_edit("duration: 20.0", "duration: " + "9" * 5000),
                                            "has too many digits"),
    "integer_beyond_float": (_edit("duration: 20.0", "duration: " + "9" * 400),
                             "duration: out of range, got <an integer of 400 digits>"),
    "huge_float_text": (_edit("dt: 0.001", "dt: 1" + "0" * 400 + ".0"), "dt: must be finite, got inf"),
    "nan_gain": (_edit("controller: {k1: 1.8, K2: 20.0}", "controller: {k1: .nan, K2: 20.0}"),
                 "controller.k1: must be finite, got nan"),
    # text with NUL, newlines, control characters
    "nul_in_name": (_edit("name: paper_case2", 'name: "pa\\0per"'), r"name: expected a plain name"),
    "newline_in_name": (_edit("name: paper_case2", 'name: "pa\\nper"'), r"got 'pa\nper'"),
    "newline_in_a_key": (_edit("controller: {k1: 1.8, K2: 20.0}", 'controller: {k1: 1.8, K2: 20.0, "K\\n3": 1}'),
                         r"controller.K\n3: unknown key"),
    "nul_in_a_top_key": (CASE2 + '"dt\\0": 1\n', r"dt\x00: unknown key; did you mean 'dt'?"),
    "escape_sequence_in_a_value": (_edit("controller: {k1: 1.8, K2: 20.0}",
                                         'controller: {k1: 1.8, K2: 20.0, barrier: "log\\e[2J"}'),
                                   r"unknown barrier 'log\x1b[2J'"),
    "nul_in_urdf_path": (_edit(f"{ROOT / 'urdf'}/two_link.urdf", '"two\\0link.urdf"'),
                         "robot.urdf: must not hold control characters"),
    "newline_in_example_name": (_edit(f"robot: {{urdf: {ROOT / 'urdf'}/two_link.urdf}}", 'robot: {example: "pan\\nda"}'),
                                r"robot.example: must not hold control characters, got 'pan\nda'"),
    "long_name": (_edit("name: paper_case2", "name: " + "x" * 100_000), "name: expected a plain name"),
    # duplicate keys
    "duplicate_nested_key": (_edit("controller: {k1: 1.8, K2: 20.0}", "controller: {k1: 1.8, k1: 5, K2: 20.0}"),
                             "line 18, column 23: duplicate key 'k1' (first given at column 14)"),
    "duplicate_top_key": (CASE2 + "dt: 0.002\n", "duplicate key 'dt' (first given at line 8)"),
    # wrong types
    "version_true": ("version: true\n" + CASE2, "version: this blf-pin reads scenario format 1, got True"),
    "version_text": ("version: '1'\n" + CASE2, "version: this blf-pin reads scenario format 1, got '1'"),
    "initial_list": (_edit("initial: {q: [-0.08, 0.05], dq: [0.0, 0.0]}", "initial: []"),
                     "initial: expected a mapping with keys ['dq', 'q'], got []"),
    "initial_zero": (_edit("initial: {q: [-0.08, 0.05], dq: [0.0, 0.0]}", "initial: 0"),
                     "initial: expected a mapping"),
    "description_number": (_edit("description: Seed paper case 2, time-varying constraint, observer on.",
                                 "description: 5"), "description: expected text, got 5"),
    "compare_text": (CASE2 + "compare: all\n", "compare: expected a mapping"),
    "from_urdf_text": (_edit("  X1: [0.14, 0.14]", "  X1: [0.14, 0.14]\n  from_urdf: 'yes'"),
                       "constraint.from_urdf: expected true or false, got 'yes'"),
    "date_as_duration": (_edit("duration: 20.0", "duration: 2001-01-01"), "duration: expected a number, got 2001-01-01"),
    "binary_as_duration": (_edit("duration: 20.0", "duration: !!binary aGVsbG8="), "expected a number, got b'hello'"),
    "set_as_gain": (_edit("controller: {k1: 1.8, K2: 20.0}", "controller: {k1: !!set {a, b}, K2: 20.0}"),
                    "controller.k1: expected a number, a list of 2 numbers or a map joint -> number, got <set>"),
    "null_key": (CASE2 + "null: 1\n", "None: unknown key"),
    "list_key": (CASE2 + "? [1, 2]\n: 1\n", "unhashable"),
    "python_tag": ("a: !!python/object/apply:os.system ['true']\n", "is not allowed"),
    # the top level
    "top_level_list": ("- 1\n- 2\n", "expected a mapping of keys at the top level, got [1, 2]"),
    "empty_file": ("", "expected a mapping of keys at the top level, got None"),
    "two_documents": ("a: 1\n---\nb: 2\n", "malformed YAML"),
    "not_utf8": (b"name: \xff\xfe\n", "not UTF-8 text: byte 0xff at offset 6"),
}


@pytest.mark.serial
@pytest.mark.parametrize("case", list(CASES))
def test_hostile_file_content_is_one_line_naming_the_problem(tmp_path, case):
    text, needle = CASES[case]
    path = tmp_path / "s.yaml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode("utf-8"))
    start = time.perf_counter()
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    elapsed = time.perf_counter() - start
    message = str(info.value)
    assert message.startswith(f"{path}: ") and needle in message, message
    assert message.isprintable() and len(message) < 1000, message  # one line, bounded
    assert elapsed < 10.0  # bounded time; a few ms for most, ~1 s at the node limit under load


@pytest.mark.parametrize("case", ["alias_bomb", "deep_lists", "nul_in_name", "duplicate_nested_key", "not_utf8"])
def test_check_exits_2_with_one_line(tmp_path, capsys, case):
    text, needle = CASES[case]
    path = tmp_path / "s.yaml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode("utf-8"))
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err and "Traceback" not in err


# ------------------------------------------------------------------ what is not a regular file
def test_a_fifo_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "s.yaml"
    os.mkfifo(fifo)
    outcome: list = []
    worker = threading.Thread(target=lambda: outcome.append(_error(lambda: load_scenario(fifo))), daemon=True)
    worker.start()
    worker.join(5.0)
    if worker.is_alive():  # unblock the reader before failing
        with open(fifo, "w"):
            pass
        pytest.fail("reading a FIFO blocked")
    assert outcome == [f"{fifo}: is a FIFO (named pipe), not a regular file"]


@pytest.mark.parametrize("target", ["/dev/zero", "/dev/null", "folder"])
def test_devices_and_folders_are_refused_before_reading(tmp_path, target):
    path = tmp_path if target == "folder" else Path(target)
    if not path.exists():
        pytest.skip(f"{target} does not exist here")
    kind = "a folder" if target == "folder" else "a character device"
    assert _error(lambda: load_scenario(path)) == f"{path}: is {kind}, not a regular file"
    link = tmp_path / "link.yaml"
    link.symlink_to(path)
    assert _error(lambda: load_scenario(link)) == f"{link}: is {kind}, not a regular file"


def test_a_file_over_the_size_limit_is_refused_before_reading(tmp_path):
    path = tmp_path / "big.yaml"
    with open(path, "wb") as fh:
        fh.truncate(MAX_FILE_BYTES + 1)  # sparse: nothing written, nothing to read
    assert "more than the 1048576 a scenario may have" in _error(lambda: load_scenario(path))
    path.write_text("a: 1\n" + "#" * (MAX_FILE_BYTES - 10) + "\n")  # just under: read, then judged
    assert "a: unknown key" in _error(lambda: load_scenario(path))


@pytest.mark.serial
def test_the_cli_on_dev_zero_and_a_fifo_exits_2_at_once(tmp_path):
    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)
    for path in ("/dev/zero", str(fifo)):
        start = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "blf_pin", "check", path], capture_output=True, text=True,
                              timeout=60)
        assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "not a regular file" in proc.stderr
        assert time.perf_counter() - start < 30  # a subprocess start under load, not a hang


def test_unreadable_and_missing_files(tmp_path):
    assert _error(lambda: load_scenario(tmp_path / "none.yaml")) == f"{tmp_path / 'none.yaml'}: file not found"
    assert "cannot read the file" in _error(lambda: read_text("bad\0path"))
    if os.geteuid() != 0:  # root reads anything
        path = tmp_path / "locked.yaml"
        path.write_text("a: 1\n")
        path.chmod(0)
        assert "cannot read the file" in _error(lambda: load_scenario(path))


# ------------------------------------------------------------------ values from Python, too
def test_hostile_python_values_get_the_same_one_line_errors():
    base = parse_yaml(CASE2)
    loop: list = []
    loop.append(loop)
    deep: list = []
    for _ in range(5000):
        deep = [deep]
    for value, needle in [(loop, "contains itself"), (deep, "nested deeper than"), (10 ** 5000, "out of range"),
                          ({"a": loop}, "contains itself"), (float("nan"), "must be finite")]:
        message = _error(lambda v=value: scenario_from_dict({**base, "duration": v}, file="api"))
        assert message.startswith("api") and needle in message and message.isprintable(), message


# ------------------------------------------------------------------ show() and one_line()
@pytest.mark.serial
def test_show_is_bounded_before_any_repr():
    bomb: list = ["x"] * 10
    for _ in range(8):
        bomb = [bomb] * 10  # 10^9 strings if expanded
    loop: dict = {}
    loop["self"] = loop
    cases = [bomb, loop, "y" * 10**7, 10**5000, {i: i for i in range(10**6)}, b"\0" * 10**6]
    for value in cases:
        start = time.perf_counter()
        text = show(value)
        assert time.perf_counter() - start < 0.5 and len(text) <= 80 and text.isprintable(), text
    assert show([1.5, "a\nb", None, True]) == "[1.5, 'a\\nb', None, True]"
    assert show({"k1": [1, 2]}) == "{'k1': [1, 2]}"
    assert show("z" * 100).endswith("...") and len(show("z" * 100)) == 80
    assert show(10**5000) == "<an integer of 5001 digits>" and show(-(10**5000 - 1)) == "<an integer of 5000 digits>"


def test_one_line_escapes_control_characters():
    assert one_line("a\nb\x00c\x1b\u2028") == "a\\nb\\x00c\\x1b\\u2028"
    assert one_line("x" * 50, 10) == "xxxxxxx..."


def _error(f) -> str:
    try:
        f()
    except (ScenarioError, ModelError) as error:
        return str(error)
    raise AssertionError("no error")


def test_a_file_name_with_a_newline_stays_one_line(tmp_path):
    path = tmp_path / "bad\nname.yaml"
    path.write_text(CASES["version_true"][0])
    message = _error(lambda: load_scenario(path))
    assert message.isprintable() and "bad\\nname.yaml: version:" in message
    assert _error(lambda: load_scenario(tmp_path / "no\nfile.yaml")).endswith("no\\nfile.yaml: file not found")
