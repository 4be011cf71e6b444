"""Jobs of a benchmark: which scenario files, which planners, in which settings."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Job:
    """One closed-loop run: a scenario file with one planner.

    Attributes
    ----------
    scenario_path : CommonRoad XML file
    planner : planner name (riskplan.planning.registry)
    predictor : predictor name (riskplan.scenario.prediction.PREDICTORS)
    replan_every : replanning period [steps]
    timeout_s : wall-clock limit of the job [s] (0 = none)
    check_feasibility : run the drivability checker's feasibility check on the driven trajectory
    horizon_steps : prediction / plan horizon handed to the planner [steps]
    config_hash : hash of the resolved planner and simulation configuration (recorded with the row)
    settings : the configuration document (YAML text, :mod:`riskplan.config_io`; "" = defaults)
    official : run CommonRoad's solution checker and benchmark cost on the driven trajectory
    solution_dir : folder for the CommonRoad solution file of the run ("" = none)
    cost_function : CommonRoad benchmark cost function id
    """

    scenario_path: str
    planner: str
    predictor: str = "ground-truth"
    replan_every: int = 1
    timeout_s: float = 600.0
    check_feasibility: bool = True
    horizon_steps: int = 30
    config_hash: str = ""
    settings: str = ""
    official: bool = True
    solution_dir: str = ""
    cost_function: str = "WX1"

    @property
    def scenario(self) -> str:
        """Scenario name: the file name without .xml (the CommonRoad benchmark id)."""
        return scenario_name(self.scenario_path)

    @property
    def key(self) -> tuple[str, str, str, int]:
        """What makes a job unique in a results table: (scenario, planner, predictor, replan_every)."""
        return (self.scenario, self.planner, self.predictor, int(self.replan_every))


def scenario_name(path: str | Path) -> str:
    name = Path(path).name
    return name[:-4] if name.endswith(".xml") else name


def read_scenario_list(list_file: str | Path) -> list[str]:
    """Scenario names of a list file (one a line, ``#`` comments, ``.xml`` optional), in its order,
    each once. Raises OSError when the file cannot be read."""
    names = (line.split("#", 1)[0].strip().removesuffix(".xml") for line in Path(list_file).read_text().splitlines())
    return [n for n in dict.fromkeys(names) if n]


def discover_scenarios(directory: str | Path, list_file: str | Path | None = None, limit: int | None = None
                       ) -> list[Path]:
    """Scenario files of a benchmark: in the list's order when a list is given, else sorted by name.

    A list's order is kept so that a run stopped early has done a known prefix of it (e.g.
    ``benchmarks/lists/dev-600-shuffled.txt``, a seeded random order: any prefix is a uniform
    random sample); ``limit`` takes the first files of that order.

    Parameters
    ----------
    directory : folder of CommonRoad XML files
    list_file : optional text file naming the files to use, one a line (``#`` comments allowed;
        names without ``.xml`` are accepted); a named file missing from ``directory`` is still a
        job (it becomes a row with outcome invalid and the reason)
    limit : keep the first ``limit`` files (of the list's order, or by name)

    Raises
    ------
    ValueError with one line when the folder or the list does not exist or names nothing.
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise ValueError(f"scenario folder {directory} does not exist")
    if list_file is not None:
        list_path = Path(list_file)
        if not list_path.is_file():
            raise ValueError(f"scenario list {list_path} does not exist")
        files = [directory / f"{n}.xml" for n in read_scenario_list(list_path)]
    else:
        files = sorted(directory.glob("*.xml"), key=lambda p: p.name)
    if limit is not None:
        files = files[: max(limit, 0)]
    if not files:
        raise ValueError(f"no scenario files in {directory}" + (f" named by {list_file}" if list_file else ""))
    return files


def make_jobs(files: list[Path], planners: list[str], replan_every: dict[str, int], predictor: str,
              timeout_s: float, check_feasibility: bool = True, horizon_steps: int = 30,
              config_hash: dict[str, str] | None = None, **extra) -> list[Job]:
    """One job per (scenario file, planner), scenario-major so that planners of one scenario run close together."""
    config_hash = config_hash or {}
    return [Job(str(f), p, predictor, int(replan_every.get(p, 1)), float(timeout_s), check_feasibility,
                horizon_steps, config_hash.get(p, ""), **extra) for f in files for p in planners]


def group_jobs(jobs: list[Job], size: int | None = None) -> list[tuple[Job, ...]]:
    """Consecutive jobs of one scenario file and one settings document, as groups of at most ``size``.

    The benchmark ships a group as one task (:func:`riskplan.bench.execute.run_group`), so that the
    scenario is loaded once for all of its planners; ``make_jobs`` orders jobs scenario-major, so a
    scenario's jobs are consecutive. ``size`` None: no limit.
    """
    groups: list[list[Job]] = []
    for job in jobs:
        last = groups[-1] if groups else None
        if (last and last[0].scenario_path == job.scenario_path and last[0].settings == job.settings
                and (size is None or len(last) < size)):
            last.append(job)
        else:
            groups.append([job])
    return [tuple(g) for g in groups]
