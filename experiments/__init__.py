"""Experiment scripts: the seed paper's results and the studies past it.

Each script is ``python -m experiments.<name> [--quick] [--out DIR]`` and
writes PNG figures, CSV tables and ``params.json`` into the untracked
``runs/experiments/<name>/`` (``.../quick/<name>/`` with ``--quick``); the
committed ``results/<name>/`` are regenerated with ``--out results/<name>``.
``python -m experiments.run_all [--out ROOT]`` runs them one after the other.

============================  ==================================================
``table1_frequencies``        seed Table 1: beam + undamped absorber frequencies
``fig4_time_response``        seed Fig. 4: midspan response, u = 0, 0.5, 1 (+1.2)
``fig5_stiffness``            seed Fig. 5: reduction against absorber stiffness k
``fig6_frequency_response``   seed Fig. 6: amplitude vs Omega_s, swept up and down
``fig7_9_dynamics``           seed Figs. 7-9: periodic / quasi-periodic / chaotic
``lock_in_map``               linear lock-in bands against simulated amplitude
``convergence``               lock-in amplitude against n_modes, n_wake, dt
``passive_vs_adaptive``       the agents' evaluation: passive vs semi-active vs RL
``reference_convergence``     optimal-gradient per speed: RMS vs evaluations, starts
============================  ==================================================
"""
