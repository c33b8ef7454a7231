"""Run the verification suite: cases -> executor -> per-case files -> results.json + REPORT.md.

Every case is a pure function of ``(kind, params, mdp payload, seed)``; seeds come from
``SeedSequence(--seed).spawn`` in suite order, so a run is reproducible and independent of
``--jobs`` and of the executor. Each finished case is written atomically to ``cases/<id>.json``;
``--resume`` reuses those whose key (specification, seed, package version and source fingerprint,
:mod:`upg_theory.verify.case`) and result checksum match, and recomputes any other file with a
note. BLAS runs on one thread for the whole run, in every process, so the bits of every number
do not depend on ``--jobs``, the core count or ``OPENBLAS_NUM_THREADS``. ``results.json`` holds no timings
(they go to ``timings.json``), so the same seed gives a byte-identical ``results.json``.
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import json
import os
import platform
import signal
import sys
import time
from pathlib import Path

import numpy as np

from ..errors import CaseError, UserInputError
from ..jsonio import dumps, ensure_writable_dir, write_text_atomic
from . import cost, outputs, report, suite
from .case import Case, mdp_digest, spec_hash
from .cases import execute
from .executors import SerialExecutor, make_executor, pin_blas_threads, terminate
from .progress import Progress as _Progress

__all__ = ["Case", "run_cases", "run_verify", "INTERRUPT_AFTER_ENV", "MAX_DENSE_BYTES"]

#: Testing aid: raise KeyboardInterrupt after this many cases have finished (simulates Ctrl-C).
INTERRUPT_AFTER_ENV = "UPG_THEORY_INTERRUPT_AFTER"

#: Largest dense copy of one MDP's kernel (S * A * S float64) that ``verify`` accepts: every case
#: works on a dense copy (the exact moments use dense solves), one per worker process.
MAX_DENSE_BYTES = 1 << 30

#: A stored case file larger than this is not one ``verify`` wrote (the largest are ~100 kB).
MAX_CASE_FILE_BYTES = 64 << 20


def _result_digest(result) -> str:
    return hashlib.sha256(dumps(result, indent=None).encode()).hexdigest()[:16]


def _note(msg: str) -> None:
    print(f"upg-theory: note: {msg}", file=sys.stderr)


def _read_stored(path: Path, key: str, case_id: str):
    """``(stored document, None)`` if ``path`` holds this case's valid result, else ``(None, why)``."""
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_CASE_FILE_BYTES + 1)   # bounded, even for an endless file
    except OSError as exc:
        return None, f"cannot be read ({exc.strerror or exc})"
    if len(raw) > MAX_CASE_FILE_BYTES:
        return None, f"is larger than {MAX_CASE_FILE_BYTES >> 20} MiB"
    try:
        doc = json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        return None, "is not UTF-8 text"
    except (ValueError, RecursionError):  # JSONDecodeError, over-long integers, deep nesting
        return None, "is not valid JSON"
    if not isinstance(doc, dict):
        return None, f"holds a JSON {type(doc).__name__}, expected an object"
    if doc.get("id") != case_id:
        return None, f"is for case {doc.get('id')!r}"
    if doc.get("spec_hash") != key:
        return None, "was computed with another specification, seed, version or code"
    result = doc.get("result")
    if not isinstance(result, dict):
        return None, "holds no result"
    if doc.get("result_sha256") != _result_digest(result):
        return None, "does not match its checksum (edited or damaged)"
    seconds = doc.get("seconds")
    if isinstance(seconds, bool) or not isinstance(seconds, (int, float)):
        doc["seconds"] = 0.0
    return doc, None


def _progress(total: int, desc: str, quiet: bool, work=None) -> _Progress:
    """The progress display of one stage of ``verify`` (see :class:`~.progress.Progress`)."""
    return _Progress(total, desc, quiet, work=work)


#: A case estimated to take at least this many CPU seconds is named with its estimate when it
#: starts (the built-in suite's cases take well under it, so their progress output is unchanged).
LONG_CASE_SECONDS = 5.0


def _in_completion_order(executor, todo, payloads, on_start=None):
    """Yield ``(item, finished future)`` for every case of ``todo``.

    In-process execution runs one case at a time, so that each finished case is written before
    the next starts (an interrupt then loses at most the running case); pools get every case at
    once and report them as they complete. Unfinished futures are cancelled on exit.
    ``on_start(case)`` is called as each case is handed to the executor.
    """
    def submit(item):
        case, ss = item[0], item[1]
        if on_start is not None:
            on_start(case)
        return executor.submit(execute, case.kind, case.params,
                               payloads.get(case.mdp) if case.mdp else None, ss)

    if isinstance(executor, SerialExecutor):
        for item in todo:
            yield item, submit(item)
        return
    futures = {submit(item): item for item in todo}
    try:
        for fut in cf.as_completed(futures):
            yield futures[fut], fut
    finally:
        for fut in futures:
            fut.cancel()


def _plan(cases, payloads, seed: int, case_dir: Path, resume: bool):
    """Split ``cases`` into reusable stored results and ``(case, seed, key, path)`` still to run."""
    seeds = np.random.SeedSequence(seed).spawn(len(cases))
    digests = {name: mdp_digest(p) for name, p in payloads.items()}
    results: dict = {}
    timings: dict = {}
    todo = []
    for case, ss in zip(cases, seeds):
        key = spec_hash(case, digests.get(case.mdp), [ss.entropy, list(ss.spawn_key)])
        path = case_dir / f"{case.id}.json"
        if resume and (path.exists() or path.is_symlink()):
            stored, why = _read_stored(path, key, case.id)
            if stored is not None:
                results[case.id] = stored["result"]
                timings[case.id] = stored["seconds"]
                continue
            _note(f"{path} {why}; recomputing it")
        todo.append((case, ss, key, path))
    return results, timings, todo


def run_cases(cases: list[Case], payloads: dict, seed: int, out: Path, *, jobs: int = 1,
              scheduler: str | None = None, resume: bool = False, quiet: bool = True,
              desc: str = "cases", executor: cf.Executor | None = None,
              estimates: dict | None = None) -> tuple[dict, dict]:
    """Execute ``cases`` and return ``(results by id, seconds by id)``.

    Finished cases are written to ``out/cases/<id>.json`` as they complete, each with the key of
    :func:`~upg_theory.verify.case.spec_hash` and a checksum of its result. With ``resume`` a stored
    file is reused only when both match; any other file is recomputed with a note naming it.
    ``executor`` (which the caller then shuts down) replaces the one ``jobs``/``scheduler`` make.
    ``estimates`` (case id -> :class:`~upg_theory.verify.cost.Estimate`): a case estimated at
    :data:`LONG_CASE_SECONDS` or more is named with its estimate in the progress as it starts.
    """
    own = executor is None
    if own:
        executor = make_executor(jobs, scheduler)   # before any folder: an unreachable scheduler
    case_dir = Path(out) / "cases"                   # leaves nothing behind
    try:
        case_dir.mkdir(parents=True, exist_ok=True)
        for tmp in case_dir.glob(".*.json.*.tmp"):   # left by a run killed mid-write (SIGKILL)
            tmp.unlink()
        results, timings, todo = _plan(cases, payloads, seed, case_dir, resume)
        _run_todo(executor, todo, payloads, results, timings, quiet, desc, estimates or {})
    except BaseException:
        terminate(executor)
        raise
    if own:
        executor.shutdown(wait=True)
    return {c.id: results[c.id] for c in cases}, timings


def _work(case, estimates: dict) -> float:
    """The cost model's estimated CPU seconds of ``case`` (one second when it has none)."""
    est = estimates.get(case.id)
    return est.seconds if est is not None else 1.0


def _announcer(bar: _Progress, estimates: dict):
    """``on_start`` of :func:`_in_completion_order`: starts the case's share of the progress and
    names a long case with its estimate."""
    def on_start(case) -> None:
        bar.start(case.id, _work(case, estimates))
        est = estimates.get(case.id)
        if est is not None and est.seconds >= LONG_CASE_SECONDS:
            bar.note(f"starting {case.id} ({est.text()} estimated)")
    return on_start


def _run_todo(executor, todo, payloads, results, timings, quiet, desc, estimates) -> None:
    stop_after = int(os.environ.get(INTERRUPT_AFTER_ENV, "0") or 0)
    bar = _progress(len(todo), desc, quiet, work=[_work(item[0], estimates) for item in todo])
    finished = 0
    ok = False
    try:
        for (case, ss, key, path), fut in _in_completion_order(executor, todo, payloads,
                                                               _announcer(bar, estimates)):
            try:
                result, seconds = fut.result()
            except Exception as exc:  # a bug in a case, not bad input: keep the others' files
                raise CaseError(case.id, exc) from exc
            result = json.loads(dumps(result, indent=None))  # canonical JSON-ready form
            write_text_atomic(path, dumps({"spec_hash": key, "id": case.id, "seconds": seconds,
                                           "result_sha256": _result_digest(result),
                                           "result": result}))
            results[case.id] = result
            timings[case.id] = seconds
            finished += 1
            bar.update(1, work=_work(case, estimates), key=case.id)
            if stop_after and finished >= stop_after:
                raise KeyboardInterrupt
        ok = True
    finally:
        bar.close(ok)


def _versions() -> dict:
    import importlib.metadata as md

    out = {"python": platform.python_version()}
    for pkg in ("upg-theory", "numpy", "scipy", "sympy", "cvxpy", "matplotlib"):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            out[pkg] = None
    return out


def _figure_names(mdps: dict, args) -> tuple[list[str], list[str]]:
    """The figures to draw and notes on those the cost model refuses (an exact-data figure on
    the first MDP estimated beyond the per-case budget, :func:`~upg_theory.verify.cost.figure_seconds`)."""
    from figures.runner import figure_names

    names = (["fig1", "fig2", "fig6", "fig7", "bias", "tightness"] if args.quick
             else figure_names())
    size = cost.MDPSize.of(next(iter(mdps.values())).mdp)
    budget = _budget(args)
    keep, notes = [], []
    for name in names:
        seconds = cost.figure_seconds(name, size)
        if seconds > budget.seconds:
            notes.append(f"figure {name}: refused, not drawn: estimated {seconds:.3g} CPU s on "
                         f"{next(iter(mdps))} > budget {budget.seconds:g} CPU s")
        else:
            keep.append(name)
    return keep, notes


def _figures_stage(out: Path, mdps: dict, args, names=None) -> list[Path]:
    """Regenerate the paper's heatmaps and the exact-data figures into ``out/figures``.

    PNG only: the report shows the PNGs; print-quality PDFs (and other formats) come from
    ``upg-theory figures --formats pdf``, which draws the same figures. ``names``: the figures
    of :func:`_figure_names` (default: all of them).
    """
    from figures.runner import run_figures

    first = next(iter(mdps))
    names = _figure_names(mdps, args)[0] if names is None else names
    size = cost.MDPSize.of(mdps[first].mdp)
    work = {name: cost.figure_seconds(name, size) for name in names}
    bar = _progress(len(names), "figures", args.quiet, work=list(work.values()))
    written: list[Path] = []
    ok = False
    try:
        for name in names:
            bar.start(name, work[name])
            written += run_figures(out=out / "figures", only=[name],
                                   formats="png",
                                   grid=60 if args.quick else 200,
                                   mdp_path=str(out / "mdps" / f"{first}.npz"), seed=args.seed)
            bar.update(1, work=work[name], key=name)
        ok = True
    finally:
        bar.close(ok)
    return written


def _name_strangers(out: Path, removed, kept, cases) -> None:
    """Notes on the files of ``out`` this run did not write: removed (an earlier run's) or kept."""
    if removed:
        _note(f"removed {len(removed)} file(s) an earlier run wrote and this one did not, from "
              f"{out}: " + ", ".join(removed[:5]) + (", ..." if len(removed) > 5 else ""))
    if kept:
        _note(f"{len(kept)} file(s) in {out} were not written by this run and are left untouched "
              "(not in the report): " + ", ".join(kept[:5]) + (", ..." if len(kept) > 5 else ""))
    ids = {f"{c.id}.json" for c in cases}
    other = sorted(p.name for p in (out / "cases").glob("*.json") if p.name not in ids)
    if other:
        _note(f"{len(other)} file(s) in {out / 'cases'} are not cases of this run (kept for "
              f"--resume, not in the report): {', '.join(other[:3])}{', ...' if len(other) > 3 else ''}")


def _check_case_paths(cases, out: Path) -> None:
    """Refuse, before any case runs, a case file's place taken by something that is not a file."""
    for case in cases:
        path = out / "cases" / f"{case.id}.json"
        if path.is_symlink() or (path.exists() and not path.is_file()):
            raise UserInputError(f"{path} is not a regular file; verify stores case {case.id} "
                                 "there, so move it or choose another --out")


def check_size(mdps: dict) -> None:
    """Refuse, before any work, an MDP whose dense copy would exceed :data:`MAX_DENSE_BYTES`.

    Raises
    ------
    UserInputError
        Naming the MDP, its size and the memory one dense copy of its kernel needs.
    """
    for name, s in mdps.items():
        S, A = s.mdp.n_states, s.mdp.n_actions
        need = 8 * S * A * S
        if need > MAX_DENSE_BYTES:
            raise UserInputError(
                f"{s.description}: S={S} A={A} is too large for verify, whose cases work on a "
                f"dense copy of P (S*A*S float64 = {need / 1e9:.3g} GB per copy; at most "
                f"{MAX_DENSE_BYTES / 1e9:.3g} GB); use the library's sparse evaluation "
                "(tabular_mdps.evaluate) for MDPs this size")


class _Terminated(KeyboardInterrupt):
    """SIGTERM, handled like Ctrl-C (workers stopped, finished cases kept)."""


def _raise_terminated(signum, frame):
    raise _Terminated


def _sigterm_as_interrupt():
    """Turn SIGTERM into :class:`_Terminated` while verify runs; returns the undo function."""
    try:
        old = signal.signal(signal.SIGTERM, _raise_terminated)
    except ValueError:  # not the main thread: leave signals alone
        return lambda: None
    return lambda: signal.signal(signal.SIGTERM, old)


def run_verify(args) -> int:
    """The ``upg-theory verify`` command (see :mod:`upg_theory.cli`). Returns the exit code."""
    if args.jobs < 1:
        raise UserInputError(f"--jobs is {args.jobs}, expected at least 1")
    if args.seed < 0:
        raise UserInputError(f"--seed is {args.seed}, expected a non-negative integer")
    if not str(args.out).strip():
        raise UserInputError("--out is empty, expected a folder for the report")
    # ---- inputs first: every bad-input error happens before any file or folder is written
    mdps = suite.build_mdps(seed=args.seed, quick=args.quick, files=args.mdp,
                            theta=getattr(args, "theta", None))
    check_size(mdps)
    outputs.check_output_folders(Path(args.out))
    executor = make_executor(args.jobs, args.scheduler)
    undo = _sigterm_as_interrupt()
    try:
        with pin_blas_threads():
            return _verify(args, mdps, executor)
    except KeyboardInterrupt as exc:
        terminate(executor)
        out = Path(args.out)
        _sweep_case_temporaries(out / "cases")
        print("upg-theory: interrupted; finished cases are kept in "
              f"{out / 'cases'} (rerun with --resume)", file=sys.stderr)
        return 143 if isinstance(exc, _Terminated) else 130
    except BaseException:
        terminate(executor)
        raise
    finally:
        undo()


def _sweep_case_temporaries(case_dir: Path) -> None:
    """Remove the temporary case files an interrupt left (a signal can strike inside ``mkstemp``,
    after the file exists and before the atomic writer could remove it)."""
    if case_dir.is_dir() and not case_dir.is_symlink():
        for tmp in case_dir.glob(".*.json.*.tmp"):
            tmp.unlink(missing_ok=True)


def _verify(args, mdps: dict, executor) -> int:
    try:
        out = ensure_writable_dir(args.out)
        with outputs.lock_output(out):
            return _verify_locked(args, mdps, executor, out)
    except UserInputError:
        executor.shutdown(wait=False, cancel_futures=True)
        raise


def _budget(args) -> "cost.Budget":
    """The per-case budget of this run: :data:`~upg_theory.verify.cost.QUICK_BUDGET` or
    :data:`~upg_theory.verify.cost.FULL_BUDGET` (``args.budget_seconds`` overrides the seconds)."""
    budget = cost.QUICK_BUDGET if args.quick else cost.FULL_BUDGET
    seconds = getattr(args, "budget_seconds", None)
    return budget if seconds is None else cost.Budget(float(seconds), budget.bytes)


def plan_cases(cases, mdps: dict, args):
    """The cost model's plan of ``cases`` (before any work): ``(cases to run, estimates by id,
    notes)``; refused cases are left out, shrunk ones carry ``params["shrunk"]``."""
    budget = _budget(args)
    sizes = {name: cost.MDPSize.of(s.mdp) for name, s in mdps.items()}
    planned = cost.plan(cases, sizes, budget)
    notes = cost.shrink_notes(planned, budget)
    for text in notes:
        _note(f"cost model: {text}")
    run = [p.case for p in planned if not p.refused]
    return run, {p.case.id: p.estimate for p in planned}, notes


def _cost_section(notes: list[str]) -> str:
    """The part of ``REPORT.md`` naming shrunk and refused cases (nothing when there are none)."""
    if not notes:
        return ""
    return ("\n## Cost model\n\nCases and figures estimated beyond the per-case budget before "
            "the run (upg_theory/verify/cost.py), shrunk or left out:\n\n"
            + "".join(f"- {t}\n" for t in notes))


def _verify_locked(args, mdps: dict, executor, out: Path) -> int:
    previous = outputs.read_manifest(out)   # before this run writes anything
    cases = suite.build_cases(mdps, quick=args.quick, out_dir=out / "counterexamples")
    cases, estimates, notes = plan_cases(cases, mdps, args)
    figure_names, figure_notes = _figure_names(mdps, args)
    for text in figure_notes:
        _note(f"cost model: {text}")
    notes += figure_notes
    _check_case_paths(cases, out)
    outputs.check_targets(out, previous, mdps, figure_names)
    payloads = {name: suite.payload(m) for name, m in mdps.items()}
    t0 = time.perf_counter()
    results, timings = run_cases(cases, payloads, args.seed, out, resume=args.resume,
                                 quiet=args.quiet, desc="cases", executor=executor,
                                 estimates=estimates)
    executor.shutdown(wait=True)
    mdp_files = suite.save_mdps(mdps, out / "mdps")
    outputs.write_manifest(out, mdp_files, keep=previous)     # owned even if stopped from here
    figure_files = _figures_stage(out, mdps, args, figure_names)
    own = mdp_files + figure_files
    outputs.write_manifest(out, own, keep=previous)
    summary = report.summarise(results, mdps)
    doc = {"meta": {"seed": args.seed, "quick": bool(args.quick), "versions": _versions(),
                    "mdps": {n: suite.describe(m) for n, m in mdps.items()},
                    "cases": [c.id for c in cases],
                    "figures": sorted(p.name for p in figure_files)},
           "summary": summary, "cases": results}
    if notes:                                   # only when the plan changed something
        doc["meta"]["cost_model"] = notes
    write_text_atomic(out / "results.json", dumps(doc))
    findings = report.proof_findings(results)
    write_text_atomic(out / "findings.json", dumps(_findings_document(findings)))
    write_text_atomic(out / "timings.json", dumps({"total_seconds": time.perf_counter() - t0,
                                                    "cases": timings}))
    write_text_atomic(out / "REPORT.md", report.render_markdown(doc, out) + _cost_section(notes))
    own += [out / n for n in ("results.json", "findings.json", "timings.json", "REPORT.md")]
    removed, kept = outputs.sweep_stale(out, previous, own)
    outputs.write_manifest(out, own)
    _name_strangers(out, removed, kept, cases)
    print(report.render_terminal(summary))
    print(f"\nreport: {out / 'REPORT.md'}")
    return 1 if report.mc_disagrees(summary) else 0


def _findings_document(findings: list) -> dict:
    """``findings.json``: the audit's findings and the coverage table of the paper (:mod:`proofs_check.coverage`).

    :func:`proofs_check.from_json` reads this object as well as the bare list earlier versions wrote.
    """
    from proofs_check.coverage import coverage_rows

    return {"findings": findings, "coverage": coverage_rows(f["id"] for f in findings)}
