"""Test tiers: which tests are marked ``integration``.

Three tiers, selected with markers (``pyproject.toml``, ``[tool.pytest.ini_options]``):

- ``pytest -m "not slow and not integration"``: the fast tier, the model,
  numerics and validation tests (about 990, the set to run while working);
- ``pytest``: the default, everything but ``slow`` (adds ``integration``);
- ``pytest -m slow``: whole reproductions and large Monte Carlo runs.

``integration`` marks the tests that run stagelab as a user runs it, or run a
whole system for seconds: a command end to end, a subprocess, a browser, the
web app's pages, the docs build, the examples, a reproduction section (the
papers' tables), an identification round trip or Monte Carlo over seeds, a
sweep on a Dask cluster, and whole-loop or long-run checks against
independent references (python-control loop tables, long simulations). The docs and example tests carry the marker themselves; every
other integration test is named in :data:`INTEGRATION` (by function name, all
parametrisations included, or ``"*"`` for a whole file).
``tests/test_tiers.py`` checks that every name listed here still exists.
"""

from __future__ import annotations

import itertools
import os
import re
from pathlib import Path

import pytest
from _pytest.mark.expression import Expression  # pytest's own parser of -m expressions
from hypothesis import settings

# Property tests draw the same examples on every run (seeded like the rest of stagelab),
# and no example database is kept between runs.
settings.register_profile("stagelab", derandomize=True, database=None)
settings.load_profile("stagelab")

ROOT = Path(__file__).resolve().parent.parent

# The command line's console takes its width from COLUMNS when stagelab.cli.common is imported
# (160 columns without it); pytest-xdist's workers start with COLUMNS=80 and LINES=24, where the
# tables of the commands run in-process wrap. Every test sees the environment of a plain run, not
# the width of the terminal or worker it was started from (tests that need COLUMNS pass it to the runner).
for _var in ("COLUMNS", "LINES"):
    os.environ.pop(_var, None)

#: Test file (relative to the repository root) -> integration tests in it;
#: ``"*"`` marks the whole file.
INTEGRATION: dict[str, tuple[str, ...] | str] = {
    # the command line end to end, subprocesses, the browser
    "tests/control/test_docs_control.py": "*",
    "tests/control/test_export.py": ("test_c_program_filters_and_blends_like_python",),
    "tests/dualstage/test_control_cli.py": "*",
    "tests/dualstage/test_identify_cli.py": "*",
    "tests/dualstage/test_identify_refusals.py": (
        "test_cli_start_values_outside_bounds_exit_2_and_keep_files",
        "test_cli_default_stage_out_is_not_replaced_without_force",
        "test_cli_fit_below_threshold_exits_3_and_writes_nothing",
        "test_cli_negative_noise_bad_prefix_and_resampling_warning",
    ),
    "tests/dualstage/test_model_cli.py": (
        "test_modes_json",
        "test_reproduction_model_section",
        "test_reproduction_model_figure",
        "test_modes_html",
    ),
    "tests/dualstage/test_iodata.py": ("test_csv_round_trip_and_netcdf",),
    "tests/dualstage/test_model_params.py": ("test_import_does_not_load_sympy_or_numba", "test_generated_code_is_current"),
    "tests/dualstage/test_simulate_batch.py": ("test_simulation_modules_import_no_dataset_plot_or_cluster_libraries",),
    "tests/dualstage/test_simulate_cli.py": ("test_cli_static_json_and_netcdf", "test_cli_steps_plot"),
    "tests/dualstage/test_robustness_cli.py": "*",  # the commands end to end, a Dask LocalCluster
    "tests/lmstage/test_cli_yaw.py": "*",
    "tests/lmstage/test_motion.py": (
        "test_cli_yaw_refuses_a_platform_that_never_moves",
        "test_cli_sweep_marks_cells_design_and_repeatability_refuse",
    ),
    "tests/lmstage/test_design.py": (
        "test_cli_design_json_and_the_written_file_evaluates_to_the_same_figure",
        "test_table11_analysis_of_the_xstage",  # the Table 11 reproduction
        "test_cli_design_refuses_an_impossible_space_before_any_work",
    ),
    "tests/lmstage/test_repeatability.py": ("test_cli_repeatability_json_and_plot",),
    "tests/sweep/test_sweep_generic.py": (
        "test_sweep_killed_with_sigkill_resumes_to_the_same_file",
        "test_dask_local_cluster_equals_in_process",  # a Dask LocalCluster
    ),
    "tests/sweep/test_sweep_lmstage.py": (
        "test_sweep_cells_equal_the_stagelab_yaw_cli_where_it_refines_the_step",
        "test_cli_sweep_writes_netcdf_json_plot",
        "test_cli_resume_computes_nothing_twice",
        "test_cli_resume_of_another_sweep_is_one_line_and_leaves_the_file",
        # a sweep on a Dask LocalCluster
        "test_yaw_model_sweep_on_local_cluster_equals_in_process",
        # chunked sweeps of many designs against the single-run integrator
        "test_chunk_policy_agrees_with_design_policy",
        "test_chunk_policy_with_stiff_friction_agrees_with_stagelab_yaw_integrator",
    ),
    "tests/test_import_weight.py": (
        "test_import_lmstage_and_load_a_stage_loads_no_heavy_dependency_nor_numba",
        "test_help_loads_no_command_module_nor_numpy_numba_or_scipy",
        "test_yaw_command_module_loads_neither_scipy_signal_nor_the_dual_stage_side",
        "test_parsing_typed_numbers_and_flags_loads_no_pydantic",
    ),
    "tests/test_report.py": ("test_cli_reproduce_html",),
    "tests/test_report_browser.py": "*",
    "tests/app/test_app_browser.py": "*",
    "tests/app/test_app_callbacks.py": "*",  # the web app's pages driven as a user drives them
    "tests/test_report_cli.py": "*",
    "tests/test_progress.py": ("test_long_commands_take_quiet",),
    "tests/test_table_units.py": ("test_every_numeric_column_of_a_command_has_a_unit",
                                  "test_identification_tables_have_units"),
    # every command's help and version, every malformed file, generated command lines
    "tests/test_cli_foundation.py": ("test_python_dash_m_stagelab_runs_the_command_line_as_the_stagelab_script",),
    "tests/test_cli_errors.py": ("test_every_command_and_group_prints_the_version",
                                 "test_every_bracket_of_every_help_text_is_shown"),
    "tests/test_malformed_inputs.py": ("test_malformed_file_gives_one_error_line",),
    "tests/test_cli_properties.py": ("test_command_lines_reach_the_run_or_fail_with_one_error_line",),
    "tests/test_cli_faults.py": ("test_output_into_a_closed_pipe_exits_quietly",
                                 "test_a_stopped_sweep_keeps_its_finished_chunks_and_says_how_to_go_on"),
    # reproduction sections: the papers' tables
    "tests/dualstage/test_reproduce_control.py": "*",
    "tests/dualstage/test_reproduce_identify.py": "*",
    "tests/lmstage/test_cho2022_reference.py": "*",
    "tests/lmstage/test_studies_tables.py": "*",
    # identification round trips and Monte Carlo over seeds
    "tests/dualstage/test_identify.py": (
        "test_noise_free_recovery_from_30_percent",
        "test_noisy_estimates_within_three_standard_errors",
        "test_standard_errors_consistent_with_monte_carlo",
        "test_gaps_in_outputs_from_30_percent",
        "test_nonlinear_stand_in_rig",
        "test_frequency_domain_standard_errors_monte_carlo",
        "test_frequency_domain_noise_free_recovery",
        "test_frequency_domain_agrees_with_time_domain",
        "test_y_g_and_J_yy_flagged",
        "test_frd_netcdf_keeps_covariance",
        # what a user does with a fit: the identified stage file, the result's forms
        "test_identified_stage_file_loads",
        "test_result_repr_and_html",
        "test_result_json_shape",
    ),
    # whole loops and long runs against independent references
    "tests/control/test_margins.py": (
        "test_margins_match_python_control_on_frd_data_of_30th_order_loop",
        "test_discrete_margins_match_python_control",
    ),
    "tests/control/test_python_control_reference.py": (
        "test_log_polar_splines_beat_re_im_splines_on_the_38_point_grid",
        "test_python_control_margin_discrete",
    ),
    # randomised property sweeps (hypothesis over systems, states or stage files)
    "tests/control/test_margins_properties.py": "*",
    "tests/lmstage/test_params.py": ("test_random_bad_files_fail_with_key",),
    "tests/control/test_tuning.py": (
        "test_tuned_discrete_loop_with_delay_meets_targets_and_is_stable",
        "test_tune_on_frd_data_meets_targets_and_agrees_with_python_control",
        "test_tuned_loop_agrees_with_python_control_stability_margins",
    ),
    "tests/dualstage/test_controller.py": (
        "test_table1_loop_table_continuous",
        "test_table1_loop_table_discrete_close_to_continuous",
        "test_tuned_controller_has_better_margins_at_same_crossover",
        "test_per_channel_tuning_meets_targets_in_its_regime",
        "test_loop_table_margins_agree_with_python_control",
    ),
    "tests/dualstage/test_model_dynamics.py": (
        "test_mass_matrix_symmetric_positive_definite",
        "test_static_deflection_equals_K_inverse_W_f",
        "test_energy_conserved_undamped_frictionless",
        "test_energy_decays_with_positive_damping",
        "test_rk4_kernel_converges",
    ),
    "tests/dualstage/test_simulate.py": (
        "test_linear_closed_loop_helper_equals_python_control",
        "test_undisturbed_traverse_has_sub_micrometre_constant_velocity_error",
        "test_static_interferometer_noise_matches_closed_loop_prediction",
        "test_nonlinear_static_noise_close_to_linear_prediction",
        "test_substep_halving_at_100mm_s_from_the_automatic_choice",
        "test_spatial_spectrum_peaks_at_pitch_harmonics",
        "test_fig10_large_step_error_is_cart_breakaway",
    ),
    "tests/test_friction.py": ("test_stiff_bristles_stable_at_the_simulator_step", "test_stiff_bristles_need_the_substeps"),
}


def _relative(path: Path) -> str:
    try:
        return path.resolve().relative_to(ROOT).as_posix()
    except ValueError:  # a test outside the repository (pytest's own tests of plugins)
        return path.as_posix()


def _may_select_integration(markexpr: str) -> bool:
    """Whether the ``-m`` expression selects some test marked ``integration``.

    Tried with ``integration`` set and every combination of the other marker
    names the expression mentions.
    """
    if not markexpr:
        return True
    expr = Expression.compile(markexpr)
    names = sorted(set(re.findall(r"[A-Za-z_]\w*", markexpr)) - {"and", "or", "not", "integration"})
    for k in range(len(names) + 1):
        for subset in itertools.combinations(names, k):
            on = {"integration", *subset}
            if expr.evaluate(lambda name, **_: name in on):
                return True
    return False


def pytest_ignore_collect(collection_path: Path, config: pytest.Config) -> bool | None:
    """Skip importing a whole-file integration module when ``-m`` deselects all of it.

    Saves the fast tier the imports of the browser and web-app test modules.
    """
    if INTEGRATION.get(_relative(collection_path)) == "*" and not _may_select_integration(config.getoption("markexpr")):
        return True
    return None


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Add the ``integration`` marker to the tests named in :data:`INTEGRATION`."""
    for item in items:
        names = INTEGRATION.get(_relative(Path(item.path)))
        if names is None:
            continue
        name = getattr(item, "originalname", item.name)
        if names == "*" or name in names:
            item.add_marker(pytest.mark.integration)
