"""Device controllers (paper §2, step 5): the exotendon tensions come from a controller that runs at its
own rate on sensors the device could have (exoskeleton joint encoders, exotendon tension), instead of
from the CMC's optimum; the patient's muscles are then resolved by the CMC for what the device leaves.

Registry: ``CONTROLLERS[name](**gains)``; see :mod:`fingerexo_cli.control.controllers`.
"""

from fingerexo_cli.control.controllers import CONTROLLERS, DeviceController, SensorReadings  # noqa: F401
