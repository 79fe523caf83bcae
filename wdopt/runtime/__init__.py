"""The runtime control library: the code that runs on the machine's computer (issue 10).

Being built for issue 10. So far it holds the serial protocol between the host computer and the
microcontroller (`wdopt.runtime.serial`); controllers, sensors and actuators follow.
"""
