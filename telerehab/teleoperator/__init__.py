"""The therapist's haptic master: the HD2-like device model and direct force reflection."""

from telerehab.teleoperator.hd2 import DeviceState, HapticDevice
from telerehab.teleoperator.reflection import ForceReflection

__all__ = ["DeviceState", "ForceReflection", "HapticDevice"]
