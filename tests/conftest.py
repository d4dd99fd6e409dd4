"""Suite-wide test settings.

Hypothesis draws its examples from a fixed seed (``derandomize``) and keeps no example database,
so every run, local or CI, tries the same cases: a failure found once is found every time, and a
fresh clone cannot pass where a developer's checkout fails.
"""

from hypothesis import settings

settings.register_profile("cooptrack", derandomize=True, database=None)
settings.load_profile("cooptrack")
