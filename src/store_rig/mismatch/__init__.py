"""Model-mismatch discovery: locate where a recording departs from the nominal model, name the
physics left out, model it, and show the fit improve.

The steps of ``store-rig diagnose`` (one module each):

1. :mod:`.simulate` -- the nominal model driven by the measured gust, started from the
   measured state, aligned with the recording;
2. :mod:`.locate` -- where the residual lives (equation/channel, time, frequency, state);
3. :mod:`.rank` -- candidate effects of :mod:`.effects` ranked by how well each explains it;
4. :mod:`.fit` -- the chosen terms estimated with uncertainty, the model re-simulated;
5.-6. :mod:`.report` -- held-out NRMSE, information criterion, whiteness, figures, summary, JSON.

:func:`.diagnose.diagnose` runs them in order.  The tool reads only the recorded sensor
channels and the nominal model configuration.
"""
