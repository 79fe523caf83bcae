"""Runtime control library: what the robot runs (STYLE.md section 9).

Sensors and actuators are small protocols (:mod:`wdopt.runtime.devices`) with a simulated
implementation on an injected clock (:mod:`wdopt.runtime.sim`, :mod:`wdopt.runtime.clock`) and
a hardware one over a serial line; every laser-on passes
:func:`wdopt.runtime.interlock.laser_may_fire`.
"""
