"""Grey-box identification of parametrised second-order MIMO models."""
