"""The model the tests' end-to-end runs use: `gr_jax_small`, kept for CI (96x128, a fraction of
`gr_jax_base`'s cost); the users' default is `gr_jax_base`."""

CI_MODEL = "gr_jax_small"
CI_MODEL_ARGS = ("--set", f"model={CI_MODEL}")  # put before the run's own --set, which win
CI_OVERRIDES = (f"model={CI_MODEL}",)  # for gr_jax.config.load_config(overrides=...)
