"""Simulated field trials: a rig's real runtime over a generated field, scored against the truth.

- :mod:`~wdopt.trial.options`: what a trial draws and perturbs (:class:`TrialOptions`);
- :mod:`~wdopt.trial.field`: the field generator (:func:`trial_field`);
- :mod:`~wdopt.trial.machine`: the simulated machine with its disturbances;
- :mod:`~wdopt.trial.run`: :func:`run_trial`, :func:`run_trials` (one kind module per machine
  kind: ``_blades`` Li 2015, ``_tines`` Zhang 2025, ``_laser`` Xiong 2017);
- :mod:`~wdopt.trial.result`: :class:`TrialRun` and :func:`summarise`;
- :mod:`~wdopt.trial.figures`: the figure of a trial.

Imports flow runtime -> trial -> cli: a trial uses the runtime as the robot does.
"""

from wdopt.trial.field import TrialField as TrialField
from wdopt.trial.field import trial_field as trial_field
from wdopt.trial.options import TrialOptions as TrialOptions
from wdopt.trial.result import TrialRun as TrialRun
from wdopt.trial.result import summarise as summarise
from wdopt.trial.run import run_trial as run_trial
from wdopt.trial.run import run_trials as run_trials
from wdopt.trial.run import trial_kind as trial_kind
