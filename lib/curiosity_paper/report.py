"""``paper/REPRODUCTION.md``: our numbers beside the paper's, with intervals and a verdict per claim.

``python -m curiosity_paper report --profile quick --seeds 0-2`` reads the runs that exist (the shipped
``paper/results/`` and the local ``results/``; it never trains), evaluates the paper's claims on them
(Pendulum's (a)-(j), :mod:`curiosity_paper.pendulum_claims`; Hopper's, Walker2d's and Meta-World's,
:mod:`curiosity_paper.env_claims`), sets Tables 5-9 beside the paper's Appendix C numbers with 95 %
bootstrap intervals over seeds, and lists the deviations of ``paper/DEVIATIONS.md``. Every scale
(``quick``, ``paper``) that has runs gets its own verdict, side by side, because a claim can hold at one
scale and not at the other. The rules of a verdict are :mod:`curiosity_paper.verdicts`'.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from curiosity_paper import env_claims, open_problems
from curiosity_paper.context import DEFAULT_SEEDS, check_profile, parse_seed_list
from curiosity_paper.labels import buffer_label
from curiosity_paper.manifest import FIGURES_DIR
from curiosity_paper.pendulum_claims import (
    CONTROL_SETTINGS_G,
    ControlRuns,
    beyond_paper_table,
    claim_a,
    claim_b,
    claim_c,
    claim_d,
    claim_e,
    claim_f,
    claim_g,
    claim_i,
    claim_j,
    consistency_checks,
    deviations_summary,
    load_control,
)
from curiosity_paper.verdicts import (
    MIN_SEEDS,
    Claim,
    SettingRuns,
    gate_on_seeds,
    load_setting,
    phase_table_with_ci,
)
from curiosity_replay import paths
from curiosity_replay.analysis.stats import N_RESAMPLES
from curiosity_replay.experiments.config import available_profiles, paper_dir
from curiosity_replay.experiments.results import atomic_write_bytes, git_commit

PROFILE_NOTES = {
    "quick": ("For Pendulum: T, every change point, N and k at 0.3 of the paper's; 1 curiosity network; 3 "
              "evaluation episodes every 1 500 steps. Each task is therefore learned for fewer updates than in "
              "the paper, which lowers every return; the claims are about orderings between buffers and "
              "shares of the buffer, which the scaling keeps."),
    "smoke": "Smoke runs are 1 200 steps long: their numbers test the pipeline and mean nothing.",
    "paper": "The paper profile is Appendix B as printed, with the decisions of SPEC §2.",
}


#: The scales the report sets side by side (smoke runs mean nothing and get a report of their own).
SCALES = ("quick", "paper")


SETTING_OF = dict(zip("abcdefg", ["prolonged"] * 4 + ["frequent", "sine", "prolonged"], strict=True))


@dataclass
class ScaleReport:
    """Everything the report says about one profile: its runs, the controls and the claims."""

    profile: str
    seeds: list[int]
    loaded: dict[str, SettingRuns | None]
    controls: dict[str, ControlRuns | None]
    claims: list[Claim]
    #: The other environments' parts (:mod:`curiosity_paper.env_claims`): (part, its runs, its claims).
    parts: list[tuple[env_claims.Part, SettingRuns | None, list[Claim]]] = field(default_factory=list)
    #: The open problems' live claims (:mod:`curiosity_paper.open_problems`).
    open_claims: list[Claim] = field(default_factory=list)

    @property
    def has_runs(self) -> bool:
        """Whether any setting or control of this profile has a run (a scale without runs is left out)."""
        return (any(r is not None for r in self.loaded.values()) or any(c is not None for c in self.controls.values())
                or any(runs is not None for _, runs, _ in self.parts))

    @property
    def all_claims(self) -> list[Claim]:
        """Pendulum's claims (a)-(j), the other environments', then the open problems', in the report's order."""
        return [*self.claims, *(c for _, _, claims in self.parts for c in claims), *self.open_claims]


def evaluate_scale(profile: str, seeds: list[int], results: str | Path | None = None,
                   shipped: str | Path | None = None) -> ScaleReport:
    """Load the runs of one profile that exist and evaluate claims (a)-(j) and the other environments' on them."""
    loaded = {s: load_setting(s, profile, seeds, results, shipped) for s in ("prolonged", "frequent", "sine")}
    controls = {s: load_control(s, profile, seeds, results, shipped) for s in CONTROL_SETTINGS_G}
    pro, freq = loaded["prolonged"], loaded["frequent"]
    claims = [claim_a(pro), claim_b(pro), claim_c(pro, freq), claim_d(pro), claim_e(freq), claim_f(loaded["sine"]),
              claim_g(pro, controls), claim_i(pro), claim_j(pro)]
    for c in claims:
        gate_on_seeds(c)
    return ScaleReport(profile, seeds, loaded, controls, claims,
                       env_claims.evaluate_parts(profile, seeds, results, shipped),
                       open_problems.open_problem_claims(profile, seeds, open_problems.result_stores(results, shipped)))


def verdict_cell(c: Claim) -> str:
    """The verdict in bold, and what it reads on seeds too few to decide it (``Claim.reading``)."""
    return f"**{c.verdict}**" + (f" ({c.reading})" if c.reading else "")


def verdict_table(scales: Sequence[ScaleReport]) -> list[str]:
    """One row per claim, one column per profile (scale) that has runs."""
    lines = ["| claim | " + " | ".join(f"`{sc.profile}`" for sc in scales) + " |", "|---|" + "---|" * len(scales)]
    for i, c in enumerate(scales[0].all_claims):
        lines.append(f"| ({c.key}) {c.text} | " + " | ".join(verdict_cell(sc.all_claims[i]) for sc in scales)
                     + " |")
    return lines


def _scale_sections(sc: ScaleReport) -> list[str]:
    """Tables 5 / 8, beyond-the-paper tables, bug checks and runs used, for one profile."""
    out = []
    for setting, file, name in (("prolonged", "table5_pendulum_prolonged.csv", "Table 5"),
                                ("frequent", "table8_pendulum_frequent.csv", "Table 8")):
        runs = sc.loaded[setting]
        out += [f"## {name}: Pendulum {setting}, ours beside the paper's (`{sc.profile}` profile)", ""]
        if runs is None:
            out += ["No runs yet.", ""]
            continue
        out += ["Ours: per seed the whole-window mean of the evaluation return inside the phase window (SPEC §2 "
                "v; the statistic the verdicts use) and, below it, `end`, the late-phase statistic (the last "
                "evaluation at or before the window's end); then the mean over seeds [95 % CI]. The column "
                "heads give the seeds per buffer. The paper's: mean ± std over 8 seeds, as printed.", ""]
        out += phase_table_with_ci(runs, file)
    for setting, runs in sc.loaded.items():
        if runs is not None:
            out += [f"## Beyond the paper: Pendulum {setting} (`{sc.profile}` profile)", "",
                    *beyond_paper_table(runs), ""]
    if any(r is not None for r in sc.loaded.values()):
        out += [f"## Checks against bugs (`{sc.profile}` profile)", "", *consistency_checks(sc.loaded), ""]
    out += [f"## Runs used (`{sc.profile}` profile)", ""]
    for setting, runs in sc.loaded.items():
        if runs is None:
            out.append(f"- {setting}: none")
            continue
        groups = runs.index.groupby("buffer", sort=False)
        out.append(f"- {setting} (config hash `{runs.cfg.config_hash()}`): "
                   + "; ".join(f"{buffer_label(b)} seeds {sorted(g['seed'])} "
                               f"({', '.join(g.sort_values('seed')['run_id'])})" for b, g in groups))
    for setting, ctrl in sc.controls.items():
        out.append(f"- {setting}: " + (f"HRBTS seeds {ctrl.seeds} ({', '.join(ctrl.run_ids)}), config hash "
                                       f"`{ctrl.cfg.config_hash()}`" if ctrl is not None else "none"))
    return [*out, ""]


def build_report(profiles: Sequence[str] | str, seeds: Mapping[str, list[int]] | list[int] | None = None,
                 results: str | Path | None = None, shipped: str | Path | None = None) -> str:
    """The whole Markdown report (see the module docstring): the verdict of each claim at each profile.

    Args:
        profiles: the profiles (scales) to set side by side; one that has no run at all is left out
            (and said so), unless it is the only one.
        seeds: per profile (a mapping) or for all of them (a list); ``None``: each profile's default.
    """
    profiles = [profiles] if isinstance(profiles, str) else list(profiles)
    if not isinstance(seeds, Mapping):
        seeds = {p: list(seeds) if seeds is not None else parse_seed_list(DEFAULT_SEEDS.get(p, "0")) for p in profiles}
    evaluated = [evaluate_scale(p, seeds[p], results, shipped) for p in profiles]
    scales = [sc for sc in evaluated if sc.has_runs] or evaluated[:1]
    empty = [sc.profile for sc in evaluated if sc not in scales]
    seed_text = "; ".join(f"{sc.profile}: {','.join(map(str, sc.seeds))}" for sc in scales)
    out = ["# Reproduction report", "",
           f"Generated by `python -m curiosity_paper report --profiles {','.join(profiles)}` (seeds asked for: "
           f"{seed_text}) at commit `{git_commit()}` on {time.strftime('%Y-%m-%d', time.gmtime())}. Every number "
           "below is computed from the runs listed at the end of each profile's part (their run ids name "
           "directories of `paper/results/`, each with a `run.json` holding the resolved config, its hash, the "
           "seed, the commit and the package versions). Intervals are 95 % percentile-bootstrap intervals of "
           f"the mean over seeds ({N_RESAMPLES} resamples); with 3 seeds they are wide, and a verdict is "
           "`holds` only "
           "when the intervals separate. Every table states the seeds per buffer it rests on.", ""]
    for sc in scales:
        cuts = (f"see `paper/profiles/{sc.profile}.toml` for what it cuts relative to the paper. "
                if (paper_dir() / "profiles" / f"{sc.profile}.toml").is_file() else "")
        out += [f"Profile `{sc.profile}`: {cuts}{PROFILE_NOTES.get(sc.profile, '')}", ""]
    if empty:
        out += [f"No runs yet at the profile(s) {', '.join(f'`{p}`' for p in empty)}: left out.", ""]
    out += ["## Verdicts", "",
            f"One column per profile (scale) that has runs. A verdict that fewer than {MIN_SEEDS} seeds per buffer "
            "cannot decide is inconclusive, and what those seeds read follows it in brackets.", "",
            *verdict_table(scales), ""]
    for i, claim in enumerate(scales[0].claims):
        out += [f"### ({claim.key}) {claim.text}", ""]
        for sc in scales:
            c = sc.claims[i]
            out += [f"#### At the `{sc.profile}` profile: **{c.verdict}**", ""]
            out += c.evidence or ["No runs of this setting exist yet at this profile."]
            out.append("")
    for sc in scales:
        out += _scale_sections(sc)
    for sc in scales:
        out += env_claims.part_sections(sc.profile, sc.parts)
    out += open_problems.part_sections([(sc.profile, sc.open_claims) for sc in scales],
                                       open_problems.result_stores(results, shipped))
    out += ["## Deviations", "", *deviations_summary(), ""]
    return "\n".join(_tables_closed(out))


def _tables_closed(lines: list[str]) -> list[str]:
    """``lines`` with a blank line after every table that a text line follows: Markdown would read that line
    as one more row of the table."""
    out: list[str] = []
    for line in lines:
        if out and out[-1].startswith("|") and line and not line.startswith("|"):
            out.append("")
        out.append(line)
    return out


def report_profiles(profile: str, profiles: str | None) -> list[str]:
    """The profiles a report covers: ``profiles`` (comma-separated) when given; else, for a scale of
    :data:`SCALES`, every scale (those without runs are left out when the report is built), so that the
    report sets the verdicts at each scale side by side; else ``profile`` alone (smoke).

    Raises:
        ValueError: an unknown profile, an empty ``profiles`` list or one naming a profile twice: refused
            here, before any run is loaded (not after every run of the profiles before it was evaluated).
    """
    try:
        check_profile(profile)
    except ValueError as err:
        raise ValueError(f"--profile: {err}") from None
    if profiles is None:
        return list(SCALES) if profile in SCALES else [profile]
    names = [p.strip() for p in profiles.split(",") if p.strip()]
    if not names:
        raise ValueError(f"--profiles {profiles!r}: give at least one profile ({', '.join(available_profiles())})")
    for i, name in enumerate(names):
        if name in names[:i]:
            raise ValueError(f"--profiles {profiles!r}: {name!r} given twice; give each profile once")
        try:
            check_profile(name)
        except ValueError as err:
            raise ValueError(f"--profiles {profiles!r}: {err}") from None
    return names


def check_out(out: Path) -> None:
    """Refuse an output path that is a directory or lies under a file, before the report is computed (the
    write comes last, after every run was loaded)."""
    if out.is_dir():
        raise ValueError(f"--out {out}: is a directory; pass a file name, e.g. {out / 'REPRODUCTION.md'}")
    try:
        paths.check_folder("--out", out.parent)
    except ValueError:
        raise ValueError(f"--out {out}: its folder cannot be made (a file is in the way); pass a path under a "
                         "folder") from None


def main(argv: list[str] | None = None) -> int:
    """``python -m curiosity_paper report``: write the report of the runs that exist; 0 on success, 2 (with
    the message) on a bad argument."""
    parser = argparse.ArgumentParser(prog="python -m curiosity_paper report",
                                     description="Write the reproduction report (never trains).")
    parser.add_argument("--profile", default="quick",
                        help="quick or paper: the report covers both scales that have runs; smoke: its own report")
    parser.add_argument("--profiles", default=None, help="comma-separated profiles to set side by side instead")
    parser.add_argument("--seeds", default=None,
                        help="seeds of --profile (of every one of --profiles); the others take their default")
    parser.add_argument("--results", default=None, help="local results cache (default: results/)")
    parser.add_argument("--shipped", default=None, help="shipped results (default: paper/results/)")
    parser.add_argument("--out", default=None,
                        help="output file (default: paper/REPRODUCTION.md, or figures/REPRODUCTION-<profile>.md "
                             "for the smoke profile, whose numbers mean nothing)")
    args = parser.parse_args(argv)
    try:
        profiles = report_profiles(args.profile, args.profiles)
        seeds = {p: parse_seed_list(args.seeds if args.seeds is not None and (args.profiles or p == args.profile)
                                    else DEFAULT_SEEDS.get(p, "0")) for p in profiles}
        default = (paper_dir() / "REPRODUCTION.md" if any(p in SCALES for p in profiles)
                   else FIGURES_DIR / f"REPRODUCTION-{'-'.join(profiles)}.md")
        out = Path(args.out).expanduser() if args.out else default
        check_out(out)
        if args.results is not None:
            paths.check_folder("--results", args.results)
        if args.shipped is not None:
            paths.check_existing_folder("--shipped", args.shipped)
        text = build_report(profiles, seeds, args.results, args.shipped)
    except ValueError as err:
        parser.exit(2, f"error: {err}\n")
    atomic_write_bytes(out, text.encode())
    print(f"wrote {out}")
    return 0

