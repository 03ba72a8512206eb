"""Per-vertex shape descriptors (each block in its own module, imported lazily by callers)."""

from nrp_core.descriptors.combined import CombinedDescriptor, combined_descriptor  # noqa: F401
from nrp_core.descriptors.curvature import curvature, gaussian_curvature, mean_curvature  # noqa: F401
from nrp_core.descriptors.eigenvalue import eigenvalue_descriptor, eigenvalue_spectrum  # noqa: F401
from nrp_core.descriptors.geodesic import geodesic_descriptor  # noqa: F401
from nrp_core.descriptors.hks import hks  # noqa: F401
from nrp_core.descriptors.shot import shot  # noqa: F401
from nrp_core.descriptors.wks import wks  # noqa: F401
