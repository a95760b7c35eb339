"""Human sessions: the study protocol run with a person at the controls (issue 15).

- :mod:`sim.session.protocol` — the steps of a session (instructions, practice,
  baselines, trials in Latin-square order, rests);
- :mod:`sim.session.control` — session clocks and the experimenter's control;
- :mod:`sim.session.trial_loop` — a trial flown through an input adapter, paced
  to the wall clock;
- :mod:`sim.session.runner` — the session into a study folder, resumable.
"""

from .control import ScriptedControl, SessionClock, SessionControl, SimulatedClock, WallClock
from .protocol import Step, session_plan
from .runner import run_session, session_paths
from .trial_loop import Pilot, PilotOperator, SyntheticPilot, WallPacer, run_piloted_trial

__all__ = ["Pilot", "PilotOperator", "ScriptedControl", "SessionClock", "SessionControl",
           "SimulatedClock", "Step", "SyntheticPilot", "WallClock", "WallPacer", "run_piloted_trial",
           "run_session", "session_paths", "session_plan"]
