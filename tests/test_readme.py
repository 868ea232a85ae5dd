"""The README agrees with the code: commands that exist, one results layout, metric units."""

import re
import shlex
from pathlib import Path

from fogpr_jax import cli
from fogpr_jax import config as C
from fogpr_jax import report as RP

REPO = Path(__file__).resolve().parents[1]
README = (REPO / "README.md").read_text()


def _commands(prog: str) -> list[list[str]]:
    """Every ``fogpr ...`` command line in the README's bash blocks (comments cut)."""
    out = []
    for block in re.findall(r"```bash\n(.*?)```", README, re.S):
        for line in block.splitlines():
            line = line.split("  #")[0].strip()
            if line.startswith(prog + " "):
                out.append(shlex.split(line))
    return out


def test_the_first_lines_are_the_install_and_test_commands():
    first = re.search(r"```bash\n(.*?)```", README, re.S).group(1).splitlines()
    assert first == [
        'python3 -m venv .venv && . .venv/bin/activate && pip install -e ".[test]" && fogpr run',
        ". .venv/bin/activate && python -m pytest -q",
    ]
    assert 'python -m pytest -q -m "not slow"' in README  # the fast tier


def test_every_fogpr_command_in_the_readme_parses_and_names_files_that_exist():
    cmds = _commands("fogpr")
    assert {c[1] for c in cmds} >= {"run", "sweep", "report", "render"}
    parser = cli.build_parser()
    for c in cmds:
        if c[1:] == ["render", "--help"]:
            continue
        args = parser.parse_args(c[1:])
        if getattr(args, "config", None):
            assert (REPO / args.config).is_file(), c


def test_report_commands_name_the_directory_the_sweep_writes():
    sweeps = {c[2]: c for c in _commands("fogpr") if c[1] == "sweep"}
    written = {C.load_config(REPO / cfg)["output"]["dir"] for cfg in sweeps}
    written.add(C.default_config()["output"]["dir"])
    reports = [c[2] for c in _commands("fogpr") if c[1] == "report"]
    assert reports and set(reports) <= written
    assert "<run>" not in README and "run-<stamp>" not in README


def test_the_quick_start_paragraph_names_the_default_output_directory():
    assert f"`{C.default_config()['output']['dir']}/`" in README.split("## ")[0]


def test_the_metrics_table_gives_every_metric_its_unit():
    section = README.split("### Metrics and units", 1)[1].split("\n## ", 1)[0]
    rows = {m: u for m, u in re.findall(r"^\| `(\w+)` \| ([^|]+) \|", section, re.M)}
    for name, (unit, _) in RP.METRICS.items():
        assert name in rows, name
        if unit != "feature":
            assert rows[name].strip() == unit, name
    for task in C.TASKS:
        assert f"| {task} | {RP.error_unit(task)} |" in section
