"""The fleet's task functions: design one group's controller, score one unit with one controller.

Every function here is pure in the sense the runner needs (:mod:`.runner`): its result depends only on
its JSON-ready inputs (drive dictionaries, file paths with their content hashes, settings) and on the
results of the tasks it depends on; it writes only below the fleet directory ``root`` (a design's
files), and returns a small JSON-ready dictionary. They run on Dask workers, print nothing and import
nothing of Dask.

A design (``hdd_design``, ``measured_design``) runs :func:`frdsynth.pipeline.design` with the group's
design members as the plants and is verified as any design is (H-infinity bounds on the model's dense
grid or on every measured point; stability by closed-loop eigenvalues of the drives' state-space models,
DSA and VCM only, or by the winding number of measured data). When the group has more members than
design members, the same checks run on the other members too, and the design is verified only when
every check on every member passed; members that break a bound or are unstable are added to the design
members, more every round, and the design is repeated until it is verified on every member, is designed on
all of them, or a round cannot be computed (:func:`_grow`; the record's ``fleet`` extension keeps the
history and the ``stop_reason``). It writes ``root/<out>/controller.json`` and ``metrics.json`` (the
design record with a ``fleet`` extension), or ``controller.unverified.json`` when a check failed or
could not be decided; a design that could not be computed at all (infeasible, solver failure) writes
``error.txt``. Files of an earlier run there that would contradict this one are removed.

A score (``hdd_score``, ``measured_score``) is one row of ``results.csv``. A unit whose strategy's
design is not verified is not scored: ``stable_*`` false, scores empty, never a success. ``hdd_check``
scores a drive with a given controller (a check strategy, no design); ``measured_fold`` is one fold of a
leave-one-out check (:mod:`.leave_one_out`). A design's result records the exception's class of a design
that could not be computed (``error``), so that a rerun can retry solver failures
(:func:`frdsynth.fleet.workflow.retry_failed`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..errors import FrdsynthError
from ..frd import FRD
from ..io.controller_json import load_controller
from ..parametrization import INTEGRATOR, Parametrization
from ..pipeline import PlantSource, design
from ..record import METRICS_FILE, record_status, save_design, write_error
from ..verify import Check, CheckKind, CheckStatus, Verification, estimate_poles_at_one, verify_design
from .results import unit_design

ADD_FIRST = 4  # members added after the first round of a growing design; twice as many every round after
BAND_HZ = (100.0, 25200.0)  # the benchmark fleet's distance band, Hz (:mod:`.hdd_fleet`)
MAX_SPLIT_DEPTH = 3  # a group one controller cannot serve is split in two at most this many times (8 parts)
SPLIT_HINT = "one controller may not serve this cluster with this spec: split it (more clusters)"


@dataclass(frozen=True)
class HddFleetPreset:
    """The benchmark fleet's design settings: the ``best`` specification of :mod:`frdsynth.hdd.presets`
    (|S| <= 6 dB DSA and 9.5 dB VCM only, objective d_p + d_f + RRO, stroke 3 sigma(y_cp) <= 50 nm) at a
    lower order on a coarser grid than the 9-case benchmark design (order 30, 5 H2 steps, 300 points,
    ~40 s for 9 plants): order 16, 3 H2 steps, :func:`frdsynth.hdd.presets.preset_grid` of 200 points (200
    equally spaced up to 25.2 kHz and 20 log-spaced below the first). Measured on the 2-core machine: a
    one-drive design 2.7 s idle, 5-6 s while other work shares the cores (benchmark case 1 alone: 3 sigma
    6.8 % Tp), a 9-drive design 11.5-20 s; scoring a drive 0.3-0.7 s more (2 s in a fresh process).
    ``solver``: the conic solver backend (``ipm`` or ``clarabel``). ``intersample``: the objective's
    position at this many instants a period (:func:`frdsynth.hdd.presets.intersample_spec`; 5: the
    score's y_c, which on some drives is 1-2 % Tp above the sampled position a design on it alone
    minimises; per drive at this order 5 instants score as 10 do, within 0.001 % Tp on drives 108, 146
    and 192 of seed 1, with H2 cones half the size; 1: the sampled position alone, the settings of fleets
    designed before it)."""

    spec: str = "best"
    order: int = 16
    points: int = 200
    iterations: int = 3
    solver: str = "ipm"
    intersample: int = 5

    def as_dict(self) -> dict:
        d = {"spec": self.spec, "order": self.order, "points": self.points, "iterations": self.iterations,
             "solver": self.solver}
        if self.intersample != 1:  # (absent: 1, the settings of fleets designed before it, which stay valid)
            d["intersample"] = self.intersample
        return d


FLEET_PRESET = HddFleetPreset()


def _none(_controller) -> list:
    return []


def _combined(ver: Verification, extra: Verification, n_others: int) -> Verification:
    named = tuple(replace(c, name=f"{c.name} (the other {n_others} member(s))") for c in extra.checks)
    return Verification(ver.checks + named)


def _write_design(root, inputs: dict, d, ver: Verification, *, fleet: dict, t0: float) -> dict:
    """Write a design with the verification ``ver`` and the ``fleet`` extension; return the design task's
    result."""
    out_rel = inputs["out"]
    d = replace(d, verification=ver, extensions={**d.extensions, "fleet": fleet})
    path = save_design(Path(root) / out_rel, d, set_aside=False)
    bad = ver.failures()
    return {"status": record_status(ver), "controller": f"{out_rel}/{path.name}",
            "metrics": f"{out_rel}/{METRICS_FILE}", "message": "" if not bad else f"{bad[0].name}: {bad[0].detail}",
            "design_time_s": time.perf_counter() - t0}


def _design_error(root, inputs: dict, exc: Exception, t0: float) -> dict:
    message = _one_line(exc)
    write_error(Path(root) / inputs["out"], message)
    return {"status": "error", "controller": None, "metrics": None, "message": message,
            "error": type(exc).__name__, "design_time_s": time.perf_counter() - t0}


def _fleet_ext(inputs: dict, design_ids: list, member_ids: list) -> dict:
    return {"strategy": inputs["strategy"], "cluster": inputs["cluster"], "members": member_ids,
            "design_members": design_ids}


def _row(inputs: dict, design: dict) -> dict:
    """A unit's row before scoring: not proven stable. ``stable_vcm_only`` is empty (not applicable) for
    measured data without a ``vcm`` channel beside others (``inputs["channels"]``)."""
    ch = inputs.get("channels")
    vcm = ch is None or ("vcm" in ch and len(ch) > 1)
    return {"drive": inputs["unit"], "strategy": inputs["strategy"], "clusters": inputs["clusters"],
            "cluster": inputs["cluster"], "controller": design["controller"], "three_sigma_pct": None,
            "max_abs_ycp_nm": None, "stable_dsa": False, "stable_vcm_only": False if vcm else None,
            "learning_converges": None, "learning_radius_dsa": None, "learning_radius_vcm_only": None}


def _failing(theta, spec, param, frd: FRD, radii=None, *, passed: bool = False) -> list[tuple[int, float]]:
    """The plants of ``frd`` to add to a growing design, worst first, as (index, level): those that break a
    bound (largest |W M| >= 1 on its points) or whose closed loop has a pole radius >= 1 (``radii``, when
    known), the level being the larger of the two. When none does on these points but their checks did not
    pass (``passed`` false: a bound broken between the points, or undecided), every plant, by level."""
    from ..maps import Evaluator

    level = np.zeros(frd.n_plants)
    if spec.hinf:
        ev = Evaluator(frd, replace(spec, objective=(), h2=()), param, {})
        level = np.max([M.max(axis=1) for M in ev.hinf_values(theta)], axis=0)
    if radii is not None:
        level = np.maximum(level, radii)
    bad = np.flatnonzero(level >= 1.0)
    if bad.size == 0 and not passed:
        bad = np.arange(frd.n_plants)
    return [(int(i), float(level[i])) for i in bad[np.argsort(-level[bad], kind="stable")]]


def _one_line(exc: Exception) -> str:
    return f"{type(exc).__name__}: {' '.join(str(exc).split())}"


def _grow(root, inputs: dict, members: list, chosen: list, attempt_for, name, t0: float, splitter=None,
          depth: int = 0) -> dict:
    """Design on ``chosen``, verify on every member, and grow the design members until the design holds on
    every member: ``attempt_for(members)`` gives ``attempt(chosen, others) -> (design, verification on every
    member, the others to add worst first as (index in others, level))`` (:func:`_failing`). After round r
    the 4 * 2^(r-1) worst (4, 8, 16, ...) are added, so the design members reach all n members in O(log n) rounds (cutting
    planes over the members). Growing stops when

    - the design is verified on every member;
    - every member is a design member (the verification on them is what it is: "designed on all members";
      a cluster whose design on all its members is not verified may need a split, ``needs_split``);
    - no other member is to be added (the design fails its own checks on its design members);
    - a round cannot be computed (infeasible or a solver failure with more members): the design before it
      is kept, unverified, and the reason is "the cluster cannot be served by one controller with this
      spec: <error>" (a first round that cannot be computed is an ``error``, :func:`_design_error`).

    The last design computed is written, verified or not, with the ``fleet`` extension's ``design_rounds``,
    ``added_members`` (its design members beyond ``chosen``), ``growth`` (per round: its design members, the others checked, its status, how
    many others break a bound or are unstable on the grid, the worst level of those to add (largest |W M|
    or pole radius; None when none is), the members added after it, or the round's ``error``),
    ``stop_reason`` and ``needs_split``. For a group of more than one
    member the result's ``message`` (the one-line reason of a design not verified) begins with the stop
    reason.

    A group that one controller cannot serve (``needs_split``: designed on all members and failed, or a
    later round that cannot be computed) is split when a ``splitter`` is given (:func:`_split`):
    ``splitter(members, chosen) -> [(members, chosen)]``, two parts of the group (k-medoids on their
    distances), each grown (and split) in turn, at most ``MAX_SPLIT_DEPTH`` times."""
    n = len(members)
    attempt = attempt_for(members)
    growth: list[dict] = []
    added: list = []
    last = None
    step = ADD_FIRST
    split = False
    while True:
        ids = {name(x) for x in chosen}
        others = [m for m in members if name(m) not in ids]
        try:
            d, ver, failing = attempt(chosen, others)
        except FrdsynthError as exc:
            if last is None:  # (not split: a spec its first design members cannot meet, parts would not)
                return _design_error(root, inputs, exc, t0)
            growth.append({"round": len(growth) + 1, "design_members": len(chosen), "error": _one_line(exc)})
            d, ver, chosen, added = last
            split = True
            stop = (f"the cluster cannot be served by one controller with this spec: {_one_line(exc)} (designing on "
                    f"{growth[-1]['design_members']} of {n} members); kept the design on {len(chosen)}, "
                    f"{ver.status.value}")
            break
        entry = {"round": len(growth) + 1, "design_members": len(chosen), "others": len(others),
                 "status": ver.status.value, "failing": sum(1 for _, level in failing if level >= 1.0),
                 "worst_level": failing[0][1] if failing else None, "added": []}
        growth.append(entry)
        last = (d, ver, chosen, list(added))
        if ver.passed:
            stop = f"verified on all {n} members"
            break
        if not others:
            split = n > 1
            stop = f"designed on all {n} members, {ver.status.value}" + (f": {SPLIT_HINT}" if split else "")
            break
        if not failing:
            stop = (f"no member outside the {len(chosen)} design members fails; the design is {ver.status.value} "
                    "on its own checks")
            break
        more = [others[i] for i, _ in failing[:step]]
        entry["added"] = [name(x) for x in more]
        added += entry["added"]
        chosen = chosen + more
        step *= 2
    fleet = {**_fleet_ext(inputs, [name(x) for x in chosen], [name(m) for m in members]), "added_members": added,
             "design_rounds": sum(1 for g in growth if "error" not in g), "growth": growth, "stop_reason": stop,
             "needs_split": split}
    out = _write_design(root, inputs, d, ver, fleet=fleet, t0=t0)
    if n > 1 and out["status"] != "verified":
        rounds = fleet["design_rounds"]
        out["message"] = (f"{stop} ({len(chosen)} design members, {rounds} round{'s' if rounds != 1 else ''})"
                          + (f"; {out['message']}" if out["message"] else ""))
    out.update(stop_reason=stop, design_rounds=fleet["design_rounds"], needs_split=split)
    # split when a member breaks a check (failed) or more members cannot be designed on (the round's error);
    # a design on all members that is only unverified (the data cannot decide) is not: its parts could not
    # decide either
    if split and splitter is not None and depth < MAX_SPLIT_DEPTH and (growth[-1].get("error") or
                                                                       out["status"] == "failed"):
        return _split(root, inputs, members, chosen, out, attempt_for, name, t0, splitter, depth)
    return out


def _split(root, inputs: dict, members: list, chosen: list, whole: dict, attempt_for, name, t0: float, splitter,
           depth: int) -> dict:
    """A group one controller could not serve (``whole``: its design task result, kept in its directory),
    split in two by ``splitter`` and each part grown (and split) in ``<out>/part-<i>`` as cluster
    ``<cluster>.<i>``. The result is verified only when every part's design is; its ``parts`` (flattened:
    one per controller) give each part's ``cluster``, ``members``, ``status``, ``controller``, ``message``,
    and :func:`.results.unit_design` picks a unit's."""
    parts = []
    for i, (mem, cho) in enumerate(splitter(members, chosen)):
        sub = {**inputs, "cluster": f"{inputs['cluster']}.{i}", "out": f"{inputs['out']}/part-{i}"}
        r = _grow(root, sub, mem, cho, attempt_for, name, time.perf_counter(), splitter, depth + 1)
        parts.extend(r["parts"] if r.get("parts") else
                     [{"cluster": sub["cluster"], "members": [name(m) for m in mem], "status": r["status"],
                       "controller": r["controller"], "metrics": r["metrics"], "message": r.get("message", "")}])
    bad = [p for p in parts if p["status"] != "verified"]
    order = ("error", "failed", "unverified")
    status = (min((p["status"] for p in bad), key=lambda st: order.index(st) if st in order else 0) if bad
              else "verified")
    sizes = "+".join(str(len(p["members"])) for p in parts)
    stop = f"split into {len(parts)} parts ({sizes} members): {whole.get('stop_reason', whole.get('message', ''))}"
    message = "" if not bad else f"{stop}; part {bad[0]['cluster']}: {bad[0]['message']}"
    return {**whole, "status": status, "controller": None, "message": message, "parts": parts,
            "stop_reason": stop, "needs_split": False, "design_time_s": time.perf_counter() - t0}


# ---------------------------------------------------------------- the benchmark fleet (drives)
def eigenvalue_checks(controller, drives) -> list[Check]:
    """Closed-loop eigenvalues of every drive's state-space model, DSA and VCM only (PZT failed)."""
    from ..hdd.stability import state_space_checks

    ids = [d.id for d in drives]
    return state_space_checks(controller, drives, names=ids, what=f"{len(drives)} drive(s)",
                              models="the drives' state-space models", evidence={"drives": ids})


def verify_on_drives(theta, spec, param, drives: list, frd: FRD, *, design_omega=None,
                     eigenvalues: bool = True) -> Verification:
    """The checks of a benchmark-fleet design on ``drives`` (``frd``: their model's FRD on a dense grid):
    H-infinity bounds on that grid, refined on the model where it cannot resolve a bound, and
    (``eigenvalues``) the closed-loop eigenvalues of their state-space models, DSA and VCM only."""
    from ..hdd.population import drive_frd

    return verify_design(theta, spec, param, frd=frd, design_omega=design_omega,
                         state_space_check=(lambda K: eigenvalue_checks(K, drives)) if eigenvalues else _none,
                         oracle=lambda om: drive_frd(drives, om))


def hdd_design(root, inputs: dict) -> dict:
    """Design one controller for a group of drives (module docstring; :func:`_grow` when members beyond
    the design members fail a check).

    ``inputs``: ``strategy``, ``cluster``, ``out`` (directory relative to ``root``), ``design_members``
    and ``members`` (``frdsynth.drive/1`` dictionaries; the design members are among the members),
    ``settings`` (:class:`HddFleetPreset` as a dictionary), ``split`` (default True: a group one controller
    cannot serve is split, :func:`_split`; the batched path's designs are not).
    """
    from ..hdd import params as P
    from ..hdd.disturbances import disturbance_spectra
    from ..hdd.lifting import CHANNELS
    from ..hdd.presets import get_preset, intersample_spec, preset_grid
    from ..hdd.population import Drive, drive_frd

    t0 = time.perf_counter()
    s = inputs["settings"]
    members = [Drive.from_dict(d) for d in inputs["members"]]
    n_inter = int(s.get("intersample", 1))
    spec = intersample_spec(get_preset(s["spec"]).spec, n_inter)
    omega = preset_grid(s["points"])
    param = Parametrization(s["order"], CHANNELS, P.TS)

    def attempt_for(members: list):
        index = {m.id: i for i, m in enumerate(members)}

        def attempt(drives: list, others: list):
            source = PlantSource(
                "hdd-fleet", f"{len(drives)} fleet drive(s) of {inputs['strategy']}, group {inputs['cluster']} (model)",
                drive_frd(drives, omega, intersample=n_inter),
                model=lambda om: drive_frd(drives, om, intersample=n_inter),
                state_space_check=lambda K: eigenvalue_checks(K, members))
            d = design(source, spec, param, spectra=lambda om: disturbance_spectra(om, drives), design_omega=omega,
                       iterations=s["iterations"], solver=s["solver"],
                       settings_extra={"preset": f"fleet ({s['spec']})", "points": s["points"]})
            if not others:
                return d, d.verification, []
            ofrd = drive_frd(others, d.verify_frd.omega)
            # their stability: the group's eigenvalue checks, which cover every member
            extra = verify_on_drives(d.synthesis.theta, spec, param, others, ofrd,
                                     design_omega=d.synthesis.design_omega, eigenvalues=False)
            # the members' pole radii (DSA, VCM only) from the group's eigenvalue checks
            radii = np.max([c.evidence["pole_radius"] for c in d.verification.of_kind(CheckKind.STABILITY_EIGENVALUES)],
                           axis=0)
            worst = _failing(d.synthesis.theta, spec, param, ofrd, radii[[index[o.id] for o in others]],
                             passed=extra.passed)
            return d, _combined(d.verification, extra, len(others)), worst

        return attempt

    def splitter(group: list, chosen: list):
        return split_in_two(drive_frd(group, omega), group, len(chosen), BAND_HZ)

    return _grow(root, inputs, members, [Drive.from_dict(d) for d in inputs["design_members"]], attempt_for,
                 lambda x: x.id, t0, splitter if inputs.get("split", True) else None)


def split_in_two(frd: FRD, group: list, n_design: int, band_hz) -> list[tuple[list, list]]:
    """The two parts of ``group`` (its plants' FRD ``frd``, one plant per member): k-medoids with k = 2 on
    the chordal distances over ``band_hz`` (seed 0), each with its design members (the medoid and the
    members that span the part, at most ``n_design``, :func:`frdsynth.fleet.cluster.design_members`)."""
    from .cluster import cluster, design_members
    from .distance import distance_matrix

    D = distance_matrix(frd, band_hz=band_hz)
    c = cluster(D, 2, 0)
    out = []
    for g in range(2):
        members = [group[i] for i in np.flatnonzero(np.asarray(c.labels) == g)]
        chosen = [group[int(i)] for i in design_members(D, c, g, max_members=max(1, n_design))]
        out.append((members, chosen))
    return out


def hdd_score(root, inputs: dict, design: dict) -> dict:
    """One drive with its strategy's controller (:func:`frdsynth.fleet.check.check_drive`): stability by
    the eigenvalues of its slow-rate closed loop (DSA and VCM only), the table's convergence when the
    controller has one, then the benchmark's time-domain score on its own model.

    ``inputs``: ``unit`` (the drive id), ``drive`` (its dictionary), ``strategy``, ``clusters``,
    ``cluster``; ``design``: the result of the design task.
    """
    design = unit_design(design, inputs["unit"])
    row = _row(inputs, design)
    if design["status"] != "verified":
        return row
    return _checked(root, row, inputs)


def hdd_check(root, inputs: dict) -> dict:
    """One drive with a given controller (a check strategy: nothing designed); as :func:`hdd_score`, with
    ``inputs["controller"]`` the controller file relative to ``root``."""
    return _checked(root, _row(inputs, {"controller": inputs["controller"]}), inputs)


def _checked(root, row: dict, inputs: dict) -> dict:
    from .check import check_drive
    from ..hdd.population import Drive

    K = load_controller(Path(root) / row["controller"])
    row.update(check_drive(K, Drive.from_dict(inputs["drive"])).row())
    return row


# ---------------------------------------------------------------- measured units
def load_units(units: list[dict], Ts: float | None) -> FRD:
    """The FRD of measured ``units`` (``name``, ``file``, ``plant``: index in the file), stacked as plants
    in the order given, channels as the first unit's. The grids were checked equal by the client."""
    from ..io.frd_files import read_frd

    files: dict = {}
    parts = []
    for u in units:
        if u["file"] not in files:
            files[u["file"]] = read_frd(u["file"], Ts=Ts, allow_pickle=u.get("allow_pickle", False))
        parts.append(files[u["file"]].select(plants=[u["plant"]]))
    first = parts[0]
    resp = np.concatenate([p.select(channels=first.channel_names).response for p in parts])
    return FRD(first.omega, resp, first.Ts, tuple(u["name"] for u in units), first.channel_names)


@dataclass(frozen=True)
class MeasuredSettings:
    """A measured fleet's design settings, resolved as ``frdsynth design`` resolves them: the task's
    ``settings`` (``Ts``, ``order``, ``iterations``, ``design_points``, ``solver``; None: the spec's, else
    the defaults) over the spec file's ``[design]`` table. ``sf``: the loaded spec file."""

    sf: object
    Ts: float | None
    order: int
    iterations: int
    integrator: bool
    design_points: int | None
    solver: str

    @classmethod
    def of(cls, inputs: dict) -> "MeasuredSettings":
        from ..io.spec_toml import load_spec

        s = inputs["settings"]
        sf = load_spec(inputs["spec"])
        opt = sf.options
        return cls(sf, s["Ts"], s["order"] or opt.get("order", 8),
                   opt.get("iterations", 2) if s["iterations"] is None else s["iterations"],
                   bool(opt.get("integrator", False)), s["design_points"] or opt.get("design_points"),
                   s["solver"] or opt.get("solver", "ipm"))

    def param(self, frd: FRD) -> Parametrization:
        return Parametrization(self.order, frd.channel_names, frd.Ts,
                               fixed_den=INTEGRATOR if self.integrator else np.ones(1))


def verify_on_units(theta, spec, param, frd: FRD, design_omega=None) -> Verification:
    """The checks of a measured design on units it may not have seen (``frd``): H-infinity bounds on all
    their measured points and the winding number with their own pole count at z = 1."""
    return verify_design(theta, spec, param, frd=frd, design_omega=design_omega, poles=estimate_poles_at_one(frd))


def measured_fit(inputs: dict, ms: MeasuredSettings, units: list):
    """Design and verify on the measured ``units`` (:func:`load_units` dictionaries; ``inputs``: ``spec``,
    ``strategy``, ``cluster``): (design, parametrisation). Its data are written beside it when it is
    written (``frd.npz``, :func:`frdsynth.record.save_design`)."""
    full = load_units(units, ms.Ts)
    param = ms.param(full)
    source = PlantSource.measured(full, files=sorted({u["file"] for u in units}),
                                  description=f"{full.n_plants} measured unit(s) of {inputs['strategy']}, "
                                              f"group {inputs['cluster']}")
    sf = ms.sf
    d = design(source, sf.spec, param, spectra=lambda om: sf.spectra(om, full.n_plants),
               design_points=ms.design_points, iterations=ms.iterations, solver=ms.solver,
               settings_extra={"spec_file": inputs["spec"]})
    return d, param


def measured_attempt(inputs: dict, ms: MeasuredSettings, units: list, others: list):
    """:func:`measured_fit` on ``units``, then the checks on the ``others`` too: (design, verification with
    the others' checks, the others to add worst first as (index, level), :func:`_failing`)."""
    d, param = measured_fit(inputs, ms, units)
    if not others:
        return d, d.verification, []
    rest = load_units(others, ms.Ts)
    spec = ms.sf.spec
    extra = verify_on_units(d.synthesis.theta, spec, param, rest, d.synthesis.design_omega)
    worst = _failing(d.synthesis.theta, spec, param, rest, passed=extra.passed)
    return d, _combined(d.verification, extra, len(others)), worst


def measured_design(root, inputs: dict) -> dict:
    """Design one controller for a group of measured units from the spec file (:func:`_grow` when
    members beyond the design members fail a check).

    ``inputs``: ``strategy``, ``cluster``, ``out``, ``design_members`` and ``members`` (unit
    dictionaries, :func:`load_units`), ``spec`` (the TOML file's path), ``settings`` (``Ts``, ``order``,
    ``iterations``, ``design_points``, ``solver``; None: the spec's, else the defaults of
    ``frdsynth design``).
    """
    t0 = time.perf_counter()
    ms = MeasuredSettings.of(inputs)
    def splitter(group: list, chosen: list):
        frd = load_units(group, ms.Ts)
        return split_in_two(frd, group, len(chosen), (float(frd.freq_hz[0]), float(frd.freq_hz[-1])))

    return _grow(root, inputs, inputs["members"], inputs["design_members"],
                 lambda _members: lambda units, others: measured_attempt(inputs, ms, units, others),
                 lambda u: u["name"], t0, splitter)


def objective_pct(frd: FRD, controller, spec, spectra: dict) -> float | None:
    """The unit's score on measured data: 100 sqrt(sum_t ||M_t D_t||^2 / sum_t ||D_t||^2) over the
    specification's objective terms t (map M_t with the controller, disturbance spectrum D_t), on the
    measured points: the objective's 3 sigma with the controller in per cent of the same disturbances'
    3 sigma unattenuated (|M| = 1). None without objective terms."""
    from ..maps import Evaluator
    from ..parametrization import theta_of
    from ..verify.controller import match_channels

    if not spec.objective:
        return None
    K, _ = match_channels(controller, frd)
    param = Parametrization(max(int(K.order), 1), frd.channel_names, frd.Ts)
    ev = Evaluator(frd, replace(spec, h2=()), param, spectra)
    theta = theta_of(K, param)
    num = sum(float(ev.term_values(theta, t)[0]) for t in spec.objective)
    den = sum(float(ev.h2_factor * (np.abs(ev.spectrum(t)[0]) ** 2 @ ev.trap)) for t in spec.objective)
    return 100.0 * float(np.sqrt(num / den)) if den > 0 else None


def measured_fold(root, inputs: dict) -> dict:
    """One fold of a leave-one-out check (:mod:`.leave_one_out`): design on ``inputs["train"]`` (unit
    dictionaries, :func:`load_units`) with the settings of :func:`measured_design`, then verify on the unit
    left out, ``inputs["held_out"]``, with the checks of every design (:func:`verify_on_units`).

    Returns ``held_out`` (its name), ``passed`` (the design verified on its own units and every check on the
    held-out unit passed), ``status`` (the held-out checks': passed, failed, unverified; ``error`` when no
    design could be computed), ``reason`` (one line, empty when passed), ``checks`` (the held-out checks)
    and ``design`` (the design's result, as :func:`measured_design`'s).
    """
    t0 = time.perf_counter()
    ms = MeasuredSettings.of(inputs)
    name = inputs["held_out"]["name"]
    try:
        d, param = measured_fit(inputs, ms, inputs["train"])
    except FrdsynthError as exc:
        info = _design_error(root, inputs, exc, t0)
        return {"held_out": name, "passed": False, "status": "error", "reason": info["message"], "checks": [],
                "design": info}
    held = load_units([inputs["held_out"]], ms.Ts)
    # none of its points was designed on: all are independent evidence
    hv = verify_on_units(d.synthesis.theta, ms.sf.spec, param, held)
    info = _write_design(root, inputs, d, d.verification, t0=t0,
                         fleet={**_fleet_ext(inputs, [u["name"] for u in inputs["train"]],
                                             [u["name"] for u in inputs["train"]]), "held_out": name})
    bad = hv.failures()
    if info["status"] != "verified":
        reason = f"the design on the other units is {info['status']}: {info['message']}"
    else:
        reason = f"{bad[0].name}: {bad[0].detail}" if bad else ""
    return {"held_out": name, "passed": info["status"] == "verified" and hv.passed, "status": hv.status.value,
            "reason": reason, "checks": [c.as_dict() for c in hv.checks], "design": info}


def measured_score(root, inputs: dict, design: dict) -> dict:
    """One measured unit with its strategy's controller (:func:`measured_row`).

    ``inputs``: ``unit`` (name), ``unit_data`` (:func:`load_units` dictionary), ``spec``, ``Ts``,
    ``channels`` (the data's), ``strategy``, ``clusters``, ``cluster``.
    """
    design = unit_design(design, inputs["unit"])
    row = _row(inputs, design)
    if design["status"] != "verified":
        return row
    frd = load_units([inputs["unit_data"]], inputs["Ts"])
    return measured_row(row, load_controller(Path(root) / design["controller"]), frd, inputs["spec"])


def measured_row(row: dict, K, frd: FRD, spec_file) -> dict:
    """``row`` with the measured unit ``frd`` checked and scored with ``K``: stability by the winding number
    with the unit's own pole count at z = 1 (every channel acting; ``stable_vcm_only`` the channel ``vcm``
    alone when the data have it beside others, else empty), True only when passed (failed or unverified:
    False), and :func:`objective_pct` of the spec as ``three_sigma_pct``; ``max_abs_ycp_nm`` stays empty
    (no stroke measured)."""
    from ..io.spec_toml import load_spec
    from ..verify.controller import analyze_frd

    a = analyze_frd(frd, K)[0]
    by_subset = dict(zip(a.subsets, a.stability))
    row["stable_dsa"] = a.stability[0].status is CheckStatus.PASSED
    vcm = by_subset.get(("vcm",)) if frd.n_channels > 1 else None
    row["stable_vcm_only"] = None if vcm is None else vcm.status is CheckStatus.PASSED
    sf = load_spec(spec_file)
    row["three_sigma_pct"] = objective_pct(frd, K, sf.spec, sf.spectra(frd.omega, 1))
    return row
