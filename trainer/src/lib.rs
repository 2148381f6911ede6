//! The TF-DQN trainer (filled by the trainer issue).
