"""The trainable model of the app: ``DrivingModel`` (perception feeding the planner), its training loss
``TrainingLoss``, the learning-rate schedule and the NaN guard. Sits above ``scene_data``."""
