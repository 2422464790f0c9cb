"""State estimation for a robot without ground truth: base state from IMU and legs, contact
wrenches from joint torques, contact states from those."""

from .base_state import BaseStateEstimator, EstimatorConfig, ImuSample
from .contact_wrench import ContactDetector, ContactWrenchObserver

__all__ = ["BaseStateEstimator", "ContactDetector", "ContactWrenchObserver", "EstimatorConfig", "ImuSample"]
