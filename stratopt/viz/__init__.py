"""Viewers of a Plan.

Submodules (import them directly; this package imports nothing, so that importing
one viewer does not pull in another's backend):

* :mod:`stratopt.viz.meshcat_scene`: the meshcat scene, its timeline animation, the
  self-contained HTML export and the loopback server (``stratopt view``).
* :mod:`stratopt.viz.html`: the page template and the remote-URL check.
* :mod:`stratopt.viz.contacts`: where both viewers draw a finger's contact
  (:func:`~stratopt.viz.contacts.contact_points`, the fingertip's point nearest the object).
* :mod:`stratopt.viz.figures`: matplotlib PNG figures (analogs of Figs. 8, 11, 12 of [HLP]_).
"""
