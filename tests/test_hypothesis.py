"""Property-based: hostile scenarios and arguments never give a traceback or a hang, and every
error is one line naming its file and key (or the option).

Scenario mutations of five shipped chain scenarios (a value replaced by an infinity, a NaN, an
extreme, a wrong type; a key deleted, misspelt or added; the file truncated, corrupted or not
UTF-8) and CLI argument sets (durations, --set paths and values, output paths, unknown options,
the other commands), all run in process through typer's ``CliRunner`` with a 2 ms duration,
each under an alarm so that a hang fails the test.
"""

import math
import re
import signal
import string
import time
import tomllib
from collections import Counter
from contextlib import contextmanager
from pathlib import Path

import pytest
import tomli_w
from conftest import SCENARIOS
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from flexlink import cli

BASES = ["seed004_single_link_pd_chain", "seed004_clamped_chain", "seed002_lsm_one_link_pd_chain",
         "seed003_tube_pid_chain", "seed000_3prr_chirp_chain"]
DATA = {name: tomllib.loads((SCENARIOS / f"{name}.toml").read_text()) for name in BASES}
DURATION = "0.002"
HANG_S = 60  # one example past this is a hang
SETTINGS = dict(deadline=None, derandomize=True, database=None, suppress_health_check=list(HealthCheck))
# tables whose keys the schema fixes (an added key is unknown there); [paper] and the name
# tables (links, sensors, ...) take any key
STRICT = re.compile(r"^(simulation|recording|arm|links\.\w+(\.material)?|sensors\.\w+|actuators\.\w+|controllers\.\w+)$")
FILE_LEVEL = ("no such scenario file", "no such reproduction file", "no such sweep file", "invalid TOML",
              "not UTF-8 text", "cannot read")
KEY = r"(\(top level\)|--[\w-]+[^:]*|\w[\w.\[\]\"'-]*)"  # a key may start with a digit (an inserted one)

EXTREMES = [math.inf, -math.inf, math.nan, 0, 0.0, -1, -1e-9, 1e-300, 1e300, 1e-12, 2**63, -(2**63), 10**30,
            True, False, "", "abc", "auto", [], [math.nan], [1, 2, 3], {}, {"kind": "nope"}]
VALUES = st.one_of(st.sampled_from(EXTREMES), st.floats(), st.integers(-(2**70), 2**70),
                   st.text(alphabet=string.printable, max_size=6), st.lists(st.floats(), max_size=3))
NAME = st.text(alphabet=string.ascii_lowercase + "_", min_size=1, max_size=8)


def paths(node, prefix=()):
    """Every key path (tables, leaves, array elements) below ``node``."""
    if isinstance(node, dict):
        for k, v in node.items():
            yield prefix + (k,)
            yield from paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield prefix + (i,)
            yield from paths(v, prefix + (i,))


def dotted(path) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


def parent_of(data, path):
    node = data
    for p in path[:-1]:
        node = node[p]
    return node


@contextmanager
def alarm(seconds: int):
    def hang(signum, frame):
        raise TimeoutError(f"no answer within {seconds} s")

    previous = signal.signal(signal.SIGALRM, hang)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def invoke(*args):
    with alarm(HANG_S):
        return CliRunner().invoke(cli.app, [str(a) for a in args])


def check_outcome(out, source: str | None, args=()) -> int:
    """No traceback; exit 0, 2 (bad input) or 3 (diverged); an error is lines of
    ``flexlink: error: <file>: <key>: message``, or naming the argument or option."""
    assert out.exception is None or isinstance(out.exception, SystemExit), repr(out.exception)
    assert out.exit_code in (0, 2, 3), (out.exit_code, out.output)
    if out.exit_code:
        lines = out.stderr.strip().splitlines()
        assert lines, out.output
        for line in lines:
            assert line.startswith("flexlink: error: "), out.stderr
            rest = line.removeprefix("flexlink: error: ")
            if source is not None and rest.startswith(f"{source}: "):
                rest = rest.removeprefix(f"{source}: ")
                assert rest.startswith(FILE_LEVEL) or re.match(KEY + ": ", rest), line
            else:
                named = [str(a) for a in args if str(a)] + ["--", "Option", "Invalid value", "No such", "Missing", "Got unexpected"]
                assert any(rest.startswith(n) for n in named), line
    return out.exit_code


@st.composite
def mutation(draw):
    """(label, base name, text of the mutated file, the key an error must name or None)."""
    base = draw(st.sampled_from(BASES))
    text = (SCENARIOS / f"{base}.toml").read_text()
    label, content, named = draw(file_mutation(tomllib.loads(text), STRICT, text))
    return label, base, content if isinstance(content, bytes) else tomli_w.dumps(content).encode(), named


def test_scenario_mutations(tmp_path, monkeypatch):
    """500 mutated scenario files run through ``flexlink run``."""
    monkeypatch.chdir(tmp_path)
    seen, start = Counter(), time.perf_counter()

    @settings(max_examples=500, **SETTINGS)
    @given(mutation())
    def check(case):
        label, base, content, named = case
        source = tmp_path / f"{base}.toml"
        source.write_bytes(content)
        out = invoke("run", source, "--duration", DURATION)
        code = check_outcome(out, str(source))
        if named is not None:
            assert code == 2 and named in out.stderr, (named, out.stderr)
        seen[label, code] += 1

    check()
    print(f"{sum(seen.values())} scenario mutations in {time.perf_counter() - start:.0f} s:", dict(seen))
    assert sum(seen.values()) >= 500


SET_VALUES = ["inf", "-inf", "nan", "1e999", "-1", "0", "1e-12", "[nan, 0, 0]", "'x'", "{", "[", "true", '"auto"',
              "1e300", "[]", "{kind = 'nope'}", "2e-5", '"RK4"', '"discrete"', "40", "0.5"]


@st.composite
def arguments(draw, folder):
    """An argument list for one of the commands, with hostile values."""
    base = draw(st.sampled_from(BASES[:3]))
    scenario = SCENARIOS / f"{base}.toml"
    keys = [dotted(p) for p in paths(DATA[base])] + ["links.nothere.length", "simulation.lenght", "a..b", "", "="]
    sets = []
    for _ in range(draw(st.integers(0, 3))):
        key = draw(st.sampled_from(keys))
        value = draw(st.one_of(st.sampled_from(SET_VALUES), st.text(string.printable, max_size=5)))
        sets += ["--set", draw(st.sampled_from([f"{key}={value}", key, f"{key}=", f"={value}"]))]
    outputs = ["x.rrd", "sub/dir/x.rrd", "x.txt", "a_file/x.rrd", "", "/proc/x.rrd", ".", "x"]
    command = draw(st.sampled_from(["run", "run", "run", "modes", "export", "list", "view", "bogus"]))
    if command == "run":
        args = ["run", scenario, *sets]
        if draw(st.booleans()):
            duration = draw(st.one_of(st.sampled_from(["inf", "nan", "-1", "0", "1e-9", "abc", "1e308", DURATION]),
                                      st.floats(1e-6, 0.003).map(str)))
            args += ["--duration", duration]
        else:
            args += ["--duration", DURATION]
        if draw(st.booleans()):
            args += [draw(st.sampled_from(["--save", "--metrics"])), folder / draw(st.sampled_from(outputs))]
        if draw(st.booleans()):
            args += [draw(st.sampled_from(["--force", "--bogus", "--spawn", "--connect"]))]
        return args
    if command == "modes":
        return ["modes", scenario, "-n", draw(st.sampled_from(["0", "-1", "1", "3", "50", "1000000000", "x"])), *sets]
    if command == "export":
        return ["export", scenario, "-o", folder / draw(st.sampled_from(outputs)), *sets]
    if command == "list":
        return ["list", "--dir", draw(st.sampled_from([folder, folder / "nothere", folder / "a_file", SCENARIOS]))]
    if command == "view":
        return ["view", draw(st.sampled_from([folder / "nothere.rrd", folder / "a_file", folder]))]
    return ["bogus", scenario]


def test_cli_argument_sets(tmp_path, monkeypatch):
    """200 argument sets for run, modes, export, list and view."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    (tmp_path / "a_file").write_text("")
    (tmp_path / "latin1.toml").write_bytes(b'name = "caf\xe9"\n')  # for list --dir
    seen, start = Counter(), time.perf_counter()

    @settings(max_examples=200, **SETTINGS)
    @given(arguments(tmp_path))
    def check(args):
        out = invoke(*args)
        source = next((str(a) for a in args if str(a).endswith(".toml")), None)
        seen[str(args[0]), check_outcome(out, source, args)] += 1

    check()
    print(f"{sum(seen.values())} argument sets in {time.perf_counter() - start:.0f} s:", dict(seen))
    assert sum(seen.values()) >= 200


@pytest.mark.parametrize("text, named", [
    ("[links.beam]\nlenght = 0.5", "links.beam.lenght: unknown key (did you mean 'length'?)"),
    ("[links.beam]\nlength = inf", "links.beam.length: must be a finite number, got inf"),
    ("[links.beam.material]\nyoung = inf", "links.beam.material.young: must be a finite number, got inf"),
    ("[simulation]\ngravity = [nan, 0, 0]", "simulation.gravity[0]: must be a finite number, got nan"),
    ("[simulation]\nduration = inf", "simulation.duration: must be a finite number, got inf"),
])
def test_the_issue_cases_name_their_key(tmp_path, monkeypatch, text, named):
    """The inputs issue 10 found reported without their key (or with a traceback)."""
    monkeypatch.chdir(tmp_path)
    table, line = text.split("\n")
    data = tomllib.loads((SCENARIOS / "seed004_clamped_chain.toml").read_text())
    node = data
    for key in table.strip("[]").split("."):
        node = node.setdefault(key, {})
    node.update(tomllib.loads(line))
    if "lenght" in line:
        del data["links"]["beam"]["length"]
    path = tmp_path / "x.toml"
    path.write_text(tomli_w.dumps(data))
    out = invoke("run", path, "--duration", DURATION)
    assert out.exit_code == 2 and f"flexlink: error: {path}: {named}" in out.stderr.splitlines(), out.stderr


# ---- issue 23: reproduction files, sweep files and the options of the other commands ------------
# Only what fails before a simulation is fuzzed: a file that validates reaches ``compare.check``
# or ``sweep.check`` (which build the rigs), stubbed here to raise ``Reached``; an option set
# always holds at least one invalid option and must be refused (exit 2) before any rig is built.
REPRODUCTIONS = SCENARIOS.parent / "reproductions"
REPRO_BASES = ["seed003", "seed002", "seed004"]


@pytest.fixture
def one_command(monkeypatch):
    """The click command of the typer app made once, not at every ``invoke`` (it costs more
    than the validation fuzzed here)."""
    import functools

    import typer.main
    import typer.testing

    monkeypatch.setattr(typer.testing, "_get_command", functools.cache(typer.main.get_command))


class Reached(Exception):
    """A fuzzed input got past validation to the point where runs would be prepared."""


def absolute_runs(data, folder):
    """The reproduction's data with its runs' scenarios as absolute paths (the file moves)."""
    for run in data.get("runs", {}).values():
        run["scenario"] = str((folder / run["scenario"]).resolve())
    return data


@contextmanager
def stubbed(monkeypatch, module, name):
    def reached(*args, **kwargs):
        raise Reached(name)

    monkeypatch.setattr(module, name, reached)
    yield


def outcome_of(out, source, args=()) -> str:
    """"reached" for an input that validated, else the exit code after ``check_outcome``."""
    if isinstance(out.exception, Reached):
        return "reached"
    return str(check_outcome(out, source, args))


@st.composite
def file_mutation(draw, data, strict, text=None):
    """(label, mutated data or bytes, the key an error must name or None) of a TOML document
    (``data``, read from ``text``): a value replaced, made non-finite, deleted or misspelt, an
    unknown key in a table whose keys the schema fixes (``strict``), or the file truncated,
    corrupted, emptied or not UTF-8."""
    kind = draw(st.sampled_from(["value", "value", "value", "non-finite", "delete", "typo", "unknown", "file"]))
    all_paths = list(paths(data))
    if kind == "file":
        text = tomli_w.dumps(data) if text is None else text
        at = draw(st.integers(0, len(text)))
        how = draw(st.sampled_from(["truncate", "insert", "empty", "binary"]))
        if how == "truncate":
            return how, text[:at].encode(), None
        if how == "insert":
            return how, (text[:at] + draw(st.text(string.printable, min_size=1, max_size=3)) + text[at:]).encode(), None
        if how == "empty":
            return how, b"", None
        return how, text[:at].encode() + b"\xff\xfe\x00" + text[at:].encode(), None
    if kind == "unknown":
        tables = [p for p in [()] + all_paths if isinstance(parent_of(data, p + ("x",)), dict) and strict.match(dotted(p))]
        table = draw(st.sampled_from(tables))
        key = "zz_" + draw(NAME)
        parent_of(data, table + (key,))[key] = draw(VALUES)
        return kind, data, f"{dotted(table + (key,)) if table else key}: unknown key"
    path = draw(st.sampled_from(all_paths))
    parent = parent_of(data, path)
    if kind == "delete":
        del parent[path[-1]]
        return kind, data, None
    if kind == "typo" and isinstance(parent, dict):
        key = path[-1]
        cut = draw(st.integers(0, len(key)))
        wrong = key[:cut] + draw(st.sampled_from(string.ascii_lowercase)) + key[cut + 1:]
        if wrong not in parent:
            parent[wrong] = parent.pop(key)
        return kind, data, None
    if kind == "non-finite":
        parent[path[-1]] = draw(st.sampled_from([math.inf, -math.inf, math.nan]))
        return kind, data, f"{dotted(path)}: must be a finite number"
    parent[path[-1]] = draw(VALUES)
    return "value", data, None


def fuzz_files(tmp_path, draw_case, run, examples=300):
    """Write each drawn file, ``run(path)`` it; returns the counts by (label, outcome)."""
    seen = Counter()

    @settings(max_examples=examples, **SETTINGS)
    @given(draw_case)
    def check(case):
        label, content, named = case
        source = tmp_path / "fuzzed.toml"
        source.write_bytes(content if isinstance(content, bytes) else tomli_w.dumps(content).encode())
        out = run(source)
        result = outcome_of(out, str(source))
        if named is not None:
            assert result == "2" and named in out.stderr, (named, out.stderr)
        seen[label, result] += 1

    check()
    return seen


REPRO_STRICT = re.compile(r"^(|runs\.\w+|rows\[\d+\](\.tolerance)?|plot|paper_notes\[\d+\]|(runs\.\w+\.)?inputs\[\d+\])$")


def test_reproduction_file_mutations(tmp_path, monkeypatch, one_command):
    """300 mutated reproduction files through ``flexlink compare``: validation only."""
    monkeypatch.chdir(tmp_path)
    bases = {name: absolute_runs(tomllib.loads((REPRODUCTIONS / f"{name}.toml").read_text()), REPRODUCTIONS)
             for name in REPRO_BASES}
    strategy = st.sampled_from(REPRO_BASES).flatmap(
        lambda name: file_mutation(tomllib.loads(tomli_w.dumps(bases[name])), REPRO_STRICT))
    from flexlink import compare

    start = time.perf_counter()
    with stubbed(monkeypatch, compare, "check"):
        seen = fuzz_files(tmp_path, strategy, lambda source: invoke("compare", source))
    print(f"{sum(seen.values())} reproduction mutations in {time.perf_counter() - start:.0f} s:", dict(seen))
    assert sum(seen.values()) >= 300 and sum(n for (label, r), n in seen.items() if r == "2") >= 100


SWEEP_BASES = {
    "grid": {"description": "d", "scenario": str(SCENARIOS / "seed004_single_link_pd_chain.toml"), "duration": 0.5,
             "seed": 1, "set": ["controllers.hub_pd.kd=0.06"],
             "metrics": ["step.hub_pd.settling_time", {"kind": "window", "series": "sensors/tip_accel.y", "stat": "rms",
                                                       "t0": 0.1, "t1": 0.5}],
             "parameters": {"controllers.hub_pd.kp": [1.0, 2.0], "links.beam.tip.mass": {"start": 0.1, "stop": 0.4, "num": 4},
                            "simulation.seed": {"start": 0, "stop": 3, "step": 1}}},
    "random": {"scenario": str(SCENARIOS / "seed004_clamped_chain.toml"), "metrics": ["vibration.tip_accel.y.rms"],
               "variants": [{"name": "a", "set": ["links.beam.elements=8"]},
                            {"name": "b", "scenario": str(SCENARIOS / "seed004_clamped_chain.toml")}],
               "random": {"samples": 3, "seed": 2, "parameters": {"links.beam.damping_ratios": {"uniform": [0.01, 0.02]},
                                                                  "links.beam.length": {"normal": [0.5, 0.01]},
                                                                  "links.beam.material.young": {"loguniform": [1e10, 2e11]}}}},
}
SWEEP_STRICT = re.compile(r"^(|variants\[\d+\]|random|parameters\.[\w.]+|random\.parameters\.[\w.]+)$")
def test_sweep_file_mutations(tmp_path, monkeypatch, one_command):
    """300 mutated sweep files through ``flexlink sweep``: validation and expansion only."""
    from flexlink import sweep

    monkeypatch.chdir(tmp_path)
    strategy = st.sampled_from(list(SWEEP_BASES)).flatmap(
        lambda name: file_mutation(tomllib.loads(tomli_w.dumps(SWEEP_BASES[name])), SWEEP_STRICT))
    start = time.perf_counter()
    with stubbed(monkeypatch, sweep, "check"):
        seen = fuzz_files(tmp_path, strategy, lambda source: invoke("sweep", source, "-o", tmp_path / "r.parquet"))
    print(f"{sum(seen.values())} sweep mutations in {time.perf_counter() - start:.0f} s:", dict(seen))
    assert sum(seen.values()) >= 300 and not (tmp_path / "r.parquet").exists()


PD_FILE = SCENARIOS / "seed004_single_link_pd_chain.toml"
TUBE_FILE = SCENARIOS / "seed003_tube_arx_chain.toml"
BAD_NUMBERS = ["0", "-1", "nan", "inf", "-inf", "abc", ""]
# per command: the positional arguments, a valid option set, and invalid options (one or more
# of which each case takes), each checked before a rig is built
COMMANDS = {
    "identify": ([TUBE_FILE], {"--input": "mfc2", "--output": "mfc2", "--na": "4", "--nb": "4"}, {
        "--na": ["0", "-3", "x", ""], "--nb": ["0", "x"], "--nk": ["-1", "y"], "--duration": BAD_NUMBERS,
        "--tune-pid": ["a,b", "1,,2", "x"], "--design": ["place", "LQG"], "-o": ["k.mat", "nowhere/k.npz"],
        "--plot": ["f.jpg", "nowhere/f.png", "."], "--band": ["x"], "--bogus": [""], "--input": [None], "paths": ["random"],
        "--set": ["x", "=1", "links.nothere.length=1", "simulation.duration=nan"]}),
    "synthesize": ([PD_FILE], {"--method": "hinf", "-o": "k.npz"}, {
        "--method": ["lqg", "", "HINF"], "-o": ["k.mat", "nowhere/k.npz", ".", None], "--rate": BAD_NUMBERS,
        "--scale": BAD_NUMBERS, "--perturb": ["links.beam.tip.mass", "x"], "--bogus": [""], "--method ": [None],
        "paths": ["random"],
        "--set": ["x", "links.beam.length=-1"]}),
    "lti": ([PD_FILE], {"--inputs": "drive", "--outputs": "hub_angle"}, {
        "--inputs": [",", " , ", None], "--outputs": [",", None], "--order": ["0", "-1", "x"], "--rate": BAD_NUMBERS,
        "--state": ["hub", "hub=x", "=1x"], "--plot": ["b.svg", "nowhere/b.png"], "--bogus": [""], "paths": ["random"],
        "--set": ["x", "simulation.dt=0"]}),
    "compare": ([REPRODUCTIONS / "seed003.toml"], {}, {
        "paths": ["random", [REPRODUCTIONS / "nothere.toml"], [PD_FILE], [REPRODUCTIONS / "seed003.toml", REPRODUCTIONS / "seed004.toml"]],
        "--plot": ["x.jpg", "nowhere/x.png"], "--save": ["a_file"], "--bogus": [""], "--strict": ["x"]}),
    "sweep": ([Path("s.toml")], {"-o": "r.parquet"}, {
        "paths": ["random", [SCENARIOS.parent / "sweeps" / "nothere.toml"], [PD_FILE], []],
        "-o": ["r.csv", "nowhere/r.parquet", "a_file/r.parquet"], "--workers": ["0", "-2", "x"],
        "--plot": ["x", ":", "a:", ":b"], "--by": ["variant"], "--bogus": [""]}),
    "serve": ([PD_FILE], {"--duration": "0.01", "--timeout": "0.5"}, {
        "--duration": BAD_NUMBERS, "--timeout": BAD_NUMBERS, "--port": ["-1", "70000", "x"],
        "--save": ["x.txt", "x"], "--metrics": ["m.rrd", "m"], "--bogus": [""],
        "paths": ["random", [PD_FILE.with_name("nothere.toml")], [REPRODUCTIONS / "seed003.toml"]],
        "--set": ["x", "controllers.hub_pd.rate=-1", "links.beam.length=nan"]}),
}


@st.composite
def invalid_options(draw, command):
    """An argument list of ``command`` with one to three invalid options (and, for a plot
    option of sweep, the figure it needs)."""
    positional, valid, invalid = COMMANDS[command]
    options, paths_, extra = dict(valid), list(positional), []
    for name in draw(st.lists(st.sampled_from(sorted(invalid)), min_size=1, max_size=3, unique=True)):
        value = draw(st.sampled_from(invalid[name]))
        if name == "paths":
            paths_ = value if value != "random" else [draw(NAME) + draw(st.sampled_from([".toml", ".json", ""]))]
        elif value is None:
            options.pop(name.strip(), None)
        elif name in ("--bogus", "--strict") or name == "--by":
            extra += [name] + ([value] if value else [])
        elif name == "--set":
            extra += ["--set", value]
        else:
            options[name] = value
    if command == "compare" and len(paths_) == 2:
        options.setdefault("--plot", "x.png")  # two files: not with --plot
    if command == "sweep" and "--plot" in options and "-o" in options and "--by" not in extra:
        options["-o"] = draw(st.sampled_from(["f.txt", "nowhere/f.png"]))  # a figure that cannot be written
    args = [command, *paths_]
    for name, value in options.items():
        args += [name] + ([value] if value != "" else [])
    return args + extra


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_invalid_options_are_refused_before_any_rig_is_built(tmp_path, monkeypatch, one_command, command):
    """300 option sets per command, each with an invalid option: exit 2 with one-line errors,
    never a rig built (``Experiment.__init__`` is stubbed to raise ``Reached``)."""
    from flexlink import compare, loop, sweep

    monkeypatch.chdir(tmp_path)
    (tmp_path / "a_file").write_text("")
    (tmp_path / "s.toml").write_text(tomli_w.dumps(SWEEP_BASES["grid"]))
    seen, start = Counter(), time.perf_counter()
    with stubbed(monkeypatch, loop.Experiment, "__init__"), stubbed(monkeypatch, compare, "check"), \
            stubbed(monkeypatch, sweep, "check"):
        @settings(max_examples=300, **SETTINGS)
        @given(invalid_options(command))
        def check(args):
            out = invoke(*args)
            source = next((str(a) for a in args[1:] if str(a).endswith(".toml")), None)
            result = outcome_of(out, source, args)
            assert result == "2", (args, result, out.output)
            seen[result] += 1

        check()
    print(f"{sum(seen.values())} {command} option sets in {time.perf_counter() - start:.0f} s")
    assert sum(seen.values()) >= 300
