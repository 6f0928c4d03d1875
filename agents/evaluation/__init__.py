"""The evaluation protocol and the evaluate command.

``conditions`` (plant changes, noise, lag, ramps, turbulence), ``rollout``
(batched episodes and their scores), ``stats`` (interquartile means,
stratified bootstrap), ``tuners`` and ``tuning`` (the tuned baselines and
their cache), ``lineup`` (who is compared, read from the controller table),
``comparison`` (controllers loaded, tuned, rolled out), ``report``
(summaries, tables, files), ``plotting``, ``suite`` (the robustness suite),
``command`` (``python -m agents.evaluate``).
"""
