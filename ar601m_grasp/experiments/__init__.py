"""The experiment harness: simulated trials scored by ground truth, seeded graspable poses,
and the bench. It uses the product (pipeline, sim, perception); the product never imports it.
"""
