"""Configuration files: every planner, sampling, cost, risk, road and simulator parameter in one
YAML document (PyYAML, ``yaml.safe_load``), mapped onto the frozen dataclass configs.

Document layout (every section and key optional; a missing key keeps its documented default)::

    planners:            # per planner name: the fields of its config dataclass, nested as they are
      hybrid:            #   HybridConfig (sampling: SamplingConfig, cost: CostWeights, refine: RefineConfig)
        sampling: {dx: 2.0, p_coll_max: 0.01}
      frenetix: {...}    #   FrenetixConfig;  mpc-only: MpcOnlyConfig;  follow: FollowerConfig
    sim: {...}           # SimConfig (horizon_steps, replan_every, check_feasibility, start_tolerance)
    road: {...}          # RoadConfig (reference path, reference velocity, time limit factor)
    predictor:
      covariance: {...}  # CovarianceModel of the chosen predictor (kind, variance, sigma0, ...)
    replan_every: {frenetix: 3}   # per-planner replanning period [steps] (bench config.json)

``riskplan config show PLANNER`` prints the effective document; a bench's ``config.json`` (JSON,
which YAML reads) is accepted as well: its last run's planner configurations, replanning periods
and horizon are taken. ``--set key=value`` overrides one dotted key (``planners.hybrid.sampling.dx=1.5``,
``sim.replan_every=3``); the value is parsed as YAML. An unknown key is a :class:`ConfigError`
naming it.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

SECTIONS = ("planners", "sim", "road", "predictor", "replan_every")


class ConfigError(ValueError):
    """A configuration file or ``--set`` that cannot be used (one line, names the key)."""


def _planner_table() -> dict[str, tuple[object, Callable]]:
    """Planner name -> (default config, factory(config) -> planner)."""
    from riskplan.planning.config import HybridConfig
    from riskplan.planning.frenetix_config import FrenetixConfig
    from riskplan.planning.mpc_only import MpcOnlyConfig
    from riskplan.planning.reference_follower import FollowerConfig

    def hybrid(name):
        def make(cfg):
            from riskplan.planning.hybrid import HybridPlanner

            return HybridPlanner(cfg, name=name)
        return make

    def frenetix(cfg):
        from riskplan.planning.frenetix_planner import FrenetixPlanner

        return FrenetixPlanner(cfg)

    def mpc(cfg):
        from riskplan.planning.mpc_only import MpcOnlyPlanner

        return MpcOnlyPlanner(cfg)

    def follow(cfg):
        from riskplan.planning.reference_follower import ReferenceFollower

        return ReferenceFollower(cfg)

    return {
        "hybrid": (HybridConfig(), hybrid("hybrid")),
        "rbfn-only": (HybridConfig(use_refinement=False), hybrid("rbfn-only")),
        "hybrid-timed": (HybridConfig(goal_timing=True), hybrid("hybrid-timed")),
        "mpc-only": (MpcOnlyConfig(), mpc),
        "frenetix": (FrenetixConfig(), frenetix),
        "follow": (FollowerConfig(), follow),
    }


def planner_names() -> list[str]:
    """Planner names that take a configuration (all registered planners)."""
    return list(_planner_table())


def to_dict(obj) -> object:
    """A dataclass config as plain dicts / lists / scalars (tuples become lists)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, list | tuple):
        return [to_dict(v) for v in obj]
    if isinstance(obj, dict):
        return {str(k): to_dict(v) for k, v in obj.items()}
    return obj


def _allowed(tp) -> tuple[type, ...]:
    """Python types a field annotation accepts (str | None -> (str, NoneType))."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        out: tuple[type, ...] = ()
        for a in typing.get_args(tp):
            out += _allowed(a)
        return out
    if origin is tuple:
        return (tuple,)
    if tp is type(None) or tp is None:
        return (type(None),)
    return (tp,) if isinstance(tp, type) else ()


def _coerce(value, current, tp, where: str):
    allowed = _allowed(tp)
    if isinstance(current, bool) or allowed == (bool,):
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if value is None:
        if type(None) in allowed or current is None:
            return None
        raise ConfigError(f"{where}: a value is required")
    if isinstance(current, tuple) or tuple in allowed:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        ref = current if isinstance(current, tuple) and current else None
        if ref is not None and len(value) != len(ref):
            raise ConfigError(f"{where}: expected {len(ref)} values, got {len(value)}")
        return tuple(float(v) if isinstance(r, float) and isinstance(v, int | float) and not isinstance(v, bool)
                     else v for v, r in zip(value, ref or value, strict=True))
    if isinstance(current, float) or (float in allowed and not isinstance(current, int)):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if isinstance(current, int) or int in allowed:
        if isinstance(value, bool) or not (isinstance(value, int) or (isinstance(value, float) and value.is_integer())):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return int(value)
    if isinstance(current, str) or str in allowed:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    return value


def apply(default, data, where: str):
    """``default`` (a frozen dataclass) with the values of the mapping ``data`` (nested for nested
    configs); ConfigError for an unknown key or a value of the wrong type."""
    if data is None:
        return default
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping of keys, got {data!r}")
    fields = {f.name: f for f in dataclasses.fields(default)}
    hints = typing.get_type_hints(type(default))
    changes = {}
    for key, value in data.items():
        if key not in fields:
            raise ConfigError(f"{where}.{key}: unknown key (known: {', '.join(fields)})")
        cur = getattr(default, key)
        if dataclasses.is_dataclass(cur):
            changes[key] = apply(cur, value, f"{where}.{key}")
        else:
            changes[key] = _coerce(value, cur, hints.get(key), f"{where}.{key}")
    try:
        return dataclasses.replace(default, **changes)
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"{where}: {exc}") from None


@dataclass(frozen=True)
class Settings:
    """A parsed configuration document (the raw mapping; resolved per planner on demand)."""

    doc: dict = field(default_factory=dict)
    source: str = ""

    def planner_config(self, name: str):
        """The effective config dataclass of planner ``name``."""
        table = _planner_table()
        if name not in table:
            from riskplan.planning.registry import planner_names as registered

            if name in registered():
                return None  # registered by other code without a config dataclass: its own defaults
            raise ConfigError(f"unknown planner {name!r}; choose from {', '.join(table)}")
        default, _ = table[name]
        return apply(default, (self.doc.get("planners") or {}).get(name), f"planners.{name}")

    def build_planner(self, name: str):
        """A planner built from its effective configuration."""
        table = _planner_table()
        if name not in table:
            from riskplan.planning.registry import build_planner

            return build_planner(name)
        return table[name][1](self.planner_config(name))

    def sim_config(self, planner: str | None = None, **overrides):
        """The effective SimConfig (``replan_every`` from ``replan_every.<planner>`` if given there)."""
        from riskplan.sim import SimConfig

        sim = dict(self.doc.get("sim") or {})
        per = self.doc.get("replan_every") or {}
        if planner is not None and planner in per and "replan_every" not in sim:
            sim["replan_every"] = per[planner]
        cfg = apply(SimConfig(), sim, "sim")
        return dataclasses.replace(cfg, **{k: v for k, v in overrides.items() if v is not None})

    def road_config(self):
        from riskplan.scenario.commonroad_io import RoadConfig

        return apply(RoadConfig(), self.doc.get("road"), "road")

    def build_predictor(self, name: str):
        from riskplan.scenario.prediction import build_predictor

        pred = build_predictor(name)
        section = self.doc.get("predictor") or {}
        if not isinstance(section, dict):
            raise ConfigError(f"predictor: expected a mapping, got {section!r}")
        unknown = [k for k in section if k != "covariance"]
        if unknown:
            raise ConfigError(f"predictor.{unknown[0]}: unknown key (known: covariance)")
        if "covariance" in section:
            pred = dataclasses.replace(pred, covariance=apply(pred.covariance, section["covariance"],
                                                              "predictor.covariance"))
        return pred

    def validate(self, planners: list[str] | tuple[str, ...] = ()) -> None:
        """Resolve every section once (unknown keys or bad values raise ConfigError)."""
        for name in (self.doc.get("planners") or {}):
            self.planner_config(name)
        for name in planners:
            if name in _planner_table():
                self.planner_config(name)
        self.sim_config()
        self.road_config()
        self.build_predictor("ground-truth")
        per = self.doc.get("replan_every") or {}
        if not isinstance(per, dict) or any(isinstance(v, bool) or not isinstance(v, int) or v < 1
                                            for v in per.values()):
            raise ConfigError("replan_every: expected a mapping of planner names to integers >= 1")

    def to_yaml(self) -> str:
        import yaml

        return yaml.safe_dump(self.doc, sort_keys=False)


def _check_top(doc: dict, where: str) -> None:
    for key in doc:
        if key not in SECTIONS:
            raise ConfigError(f"{where}: unknown key {key!r} (known: {', '.join(SECTIONS)})")
    planners = doc.get("planners") or {}
    if not isinstance(planners, dict):
        raise ConfigError(f"{where}: planners must be a mapping of planner names")
    known = _planner_table()
    for name in planners:
        if name not in known:
            raise ConfigError(f"{where}: planners.{name}: unknown planner (known: {', '.join(known)})")


def _from_bench_json(doc: dict) -> dict:
    """The configuration document of a bench's config.json (its last run)."""
    runs = doc.get("runs") or []
    if not runs:
        raise ConfigError("config.json has no runs")
    last = runs[-1]
    out: dict = {"planners": {}, "replan_every": {}, "sim": {}}
    for name, res in (last.get("planners") or {}).items():
        if res.get("planner_config") is not None:
            out["planners"][name] = res["planner_config"]
        if res.get("replan_every"):
            out["replan_every"][name] = int(res["replan_every"])
        if "horizon_steps" in res:
            out["sim"]["horizon_steps"] = int(res["horizon_steps"])
        if "check_feasibility" in res:
            out["sim"]["check_feasibility"] = bool(res["check_feasibility"])
    settings = (last.get("bench") or {}).get("settings")
    if isinstance(settings, str) and settings:
        import yaml

        settings = yaml.safe_load(settings)
    if isinstance(settings, dict):
        for key in ("road", "predictor"):
            if key in settings:
                out[key] = settings[key]
        if "sim" in settings:
            out["sim"] = {**settings["sim"], **out["sim"]}
    return {k: v for k, v in out.items() if v}


def _set(doc: dict, assignment: str) -> None:
    import yaml

    if "=" not in assignment:
        raise ConfigError(f"--set {assignment!r}: expected key=value, e.g. planners.hybrid.sampling.dx=1.5")
    key, _, raw = assignment.partition("=")
    parts = [p for p in key.strip().split(".") if p]
    if not parts:
        raise ConfigError(f"--set {assignment!r}: empty key")
    try:
        value = yaml.safe_load(raw) if raw.strip() else None
    except yaml.YAMLError:
        value = raw
    node = doc
    for p in parts[:-1]:
        nxt = node.get(p)
        if nxt is None:
            nxt = node[p] = {}
        if not isinstance(nxt, dict):
            raise ConfigError(f"--set {key}: {p} is a value, not a section")
        node = nxt
    node[parts[-1]] = value


def load_settings(path: str | None = None, assignments: list[str] | tuple[str, ...] = (),
                  planners: list[str] | tuple[str, ...] = ()) -> Settings:
    """Read a configuration file (YAML, or a bench's config.json) and apply ``--set`` assignments.

    Raises
    ------
    ConfigError with one line: missing or unreadable file, not a mapping, unknown key, wrong type.
    """
    import yaml

    doc: dict = {}
    source = ""
    if path:
        p = Path(path)
        if not p.is_file():
            raise ConfigError(f"config file {path} does not exist")
        try:
            loaded = yaml.safe_load(p.read_text())
        except (yaml.YAMLError, UnicodeDecodeError) as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise ConfigError(f"config file {path}: not valid YAML ({first})") from None
        if loaded is None:
            loaded = {}
        if not isinstance(loaded, dict):
            raise ConfigError(f"config file {path}: expected a mapping at the top level")
        doc = _from_bench_json(loaded) if "runs" in loaded else loaded
        source = str(path)
    for a in assignments:
        _set(doc, a)
    _check_top(doc, source or "--set")
    settings = Settings(doc, source)
    settings.validate(planners)
    return settings


def effective_document(planner: str, settings: Settings | None = None, predictor: str = "ground-truth") -> dict:
    """The full effective configuration of one planner (and predictor): every key with its value."""
    settings = settings or Settings()
    return {"planners": {planner: to_dict(settings.planner_config(planner))},
            "sim": to_dict(settings.sim_config(planner)),
            "road": to_dict(settings.road_config()),
            "predictor": {"covariance": to_dict(settings.build_predictor(predictor).covariance)}}


def load_settings_text(text: str) -> Settings:
    """Settings from a YAML document's text ("" = defaults), as shipped to bench workers."""
    import yaml

    if not text:
        return Settings()
    doc = yaml.safe_load(text) or {}
    _check_top(doc, "settings")
    return Settings(doc, "settings")
