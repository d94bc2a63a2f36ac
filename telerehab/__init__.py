"""telerehab: telerehabilitation master-slave teleoperation with learning from demonstration."""

__version__ = "0.1.0"
