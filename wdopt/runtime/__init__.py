"""Runtime control library: what the robot runs (STYLE.md section 9).

Sensors and actuators are small protocols (:mod:`wdopt.runtime.devices`) with a simulated
implementation on an injected clock (:mod:`wdopt.runtime.sim`, :mod:`wdopt.runtime.clock`) and
a hardware one over the serial line to the microcontroller (:mod:`wdopt.runtime.hardware`, on
:mod:`wdopt.runtime.serial`: line format, host link, an emulated microcontroller with its
watchdog); every laser-on passes :func:`wdopt.runtime.interlock.laser_may_fire`. Camera frames
arrive through one protocol (:mod:`wdopt.runtime.frames`) from a simulated camera over a field
layout (:mod:`wdopt.runtime.field`), recorded folders, video files or cameras
(:mod:`wdopt.runtime.sources`). The controllers (:mod:`wdopt.runtime.controllers`, one per kind of
machine, on :mod:`wdopt.runtime.controller`) are driven by the run loop
(:mod:`wdopt.runtime.runner`, checks in :mod:`wdopt.runtime.health`), put together by
:mod:`wdopt.runtime.session`; every observation and device call goes to the run log
(:mod:`wdopt.runtime.log`, :mod:`wdopt.runtime.recording`) that :mod:`wdopt.runtime.replay` runs
again.
"""
