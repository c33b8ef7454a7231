"""Gymnasium toy-text environments shipped as package data, so that no Gymnasium install is needed.

``tabular_mdps/data/`` holds the MDPs that :func:`~tabular_mdps.gymnasium_import.from_gymnasium`
imports from FrozenLake 4x4 (slippery), CliffWalking and Taxi (``time_limit="ignore"``: the
infinite-horizon discounted MDP, one sink state last; rewards on transitions), written by
:func:`~tabular_mdps.io.save_mdp` in the sparse ``.npz`` layout (``r_data`` aligned with
``P_data``). ``gym_tables.json`` beside them records, per table, the Gymnasium version, the
environment id and keyword arguments, the time limit and how it was handled, the sink index, the
discount stored with the table and the file's SHA-256.

:func:`gym_table` loads one; :func:`build_gym_table` re-imports it from the installed Gymnasium
(what the test of the tables compares with), and :func:`write_gym_tables` regenerates the folder.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from importlib import resources
from pathlib import Path

from .gymnasium_import import TimeLimitIgnoredWarning, import_gymnasium
from .io import atomic_write, load_mdp, save_mdp
from .model import FiniteMDP

__all__ = ["GYM_TABLES", "gym_table", "gym_table_provenance", "build_gym_table", "write_gym_tables"]

#: name -> (Gymnasium id, keyword arguments of ``gym.make``, file, discount stored with the table).
GYM_TABLES = {
    "FrozenLake-v1": ("FrozenLake-v1", {"map_name": "4x4", "is_slippery": True},
                      "frozenlake_4x4_slippery.npz", 0.95),
    "CliffWalking-v1": ("CliffWalking-v1", {}, "cliffwalking.npz", 0.95),
    "Taxi-v4": ("Taxi-v4", {}, "taxi.npz", 0.95),
}
PROVENANCE_FILE = "gym_tables.json"


def _data_file(name: str):
    return resources.files("tabular_mdps").joinpath("data", name)


def _check_name(name: str) -> None:
    if name not in GYM_TABLES:
        raise ValueError(f"no shipped table {name!r}, expected one of {', '.join(GYM_TABLES)}")


def gym_table_provenance(name: str | None = None) -> dict:
    """The provenance record of one shipped table (or ``{name: record}`` of all)."""
    with resources.as_file(_data_file(PROVENANCE_FILE)) as f:
        doc = json.loads(Path(f).read_text(encoding="utf-8"))
    if name is None:
        return doc
    _check_name(name)
    return doc[name]


def gym_table(name: str, gamma: float | None = None) -> FiniteMDP:
    """A shipped Gymnasium table as a FiniteMDP, without Gymnasium.

    Parameters
    ----------
    name : {"FrozenLake-v1", "CliffWalking-v1", "Taxi-v4"}
        FrozenLake is the 4x4 slippery map; see :data:`GYM_TABLES` and :func:`gym_table_provenance`.
    gamma : float, optional
        Discount factor (default: the one stored, 0.95).

    Returns
    -------
    FiniteMDP
        Rewards on transitions; the absorbing zero-reward sink is the last state; ``rho`` is the
        environment's initial-state distribution; dense kernel (these tables have <= 501 states).
    """
    _check_name(name)
    with resources.as_file(_data_file(GYM_TABLES[name][2])) as f:
        mdp = load_mdp(f).to_dense()
    return mdp if gamma is None else mdp.with_gamma(gamma)


def build_gym_table(name: str):
    """Re-import a shipped table from the installed Gymnasium; ``(GymnasiumImport, record)``."""
    import gymnasium as gym

    _check_name(name)
    env_id, kwargs, fname, gamma = GYM_TABLES[name]
    env = gym.make(env_id, **kwargs)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TimeLimitIgnoredWarning)   # recorded in the provenance
            imp = import_gymnasium(env, gamma=gamma, time_limit="ignore", sparse=True)
    finally:
        env.close()
    record = {"file": fname, "env_id": env_id, "kwargs": kwargs,
              "gymnasium_version": gym.__version__,
              "time_limit": {"max_episode_steps": imp.horizon, "handling": "ignore"},
              "n_env_states": imp.n_env_states, "sink": imp.sink, "gamma": gamma,
              "rho": "env.unwrapped.initial_state_distrib",
              "rewards": "on transitions, r_data aligned with P_data"}
    return imp, record


def write_gym_tables(folder=None) -> dict:
    """Regenerate every shipped table and the provenance file in ``folder`` (default: the package's)."""
    folder = Path(folder) if folder is not None else Path(__file__).with_name("data")
    folder.mkdir(parents=True, exist_ok=True)
    doc = {}
    for name in GYM_TABLES:
        imp, record = build_gym_table(name)
        path = folder / record["file"]
        save_mdp(imp.mdp, path)
        record["sha256"] = hashlib.sha256(path.read_bytes()).hexdigest()
        doc[name] = record
    text = json.dumps(doc, indent=2, sort_keys=True) + "\n"
    atomic_write(folder / PROVENANCE_FILE, lambda fh: fh.write(text.encode("utf-8")))
    return doc
