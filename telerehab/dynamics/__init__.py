"""The controller's model of the robot (Pinocchio)."""
