"""Fracture-network geometry: reading, cleaning to a fixed point, polylines and gmsh meshing."""
from .cleanup import CleaningReport, Network, clean_network
from .mesher import ALGORITHMS, MeshError, TriMesh, mesh_network, verify_mesh
from .network import NetworkError, box_array, read_network_csv, segments_array

__all__ = [
    "ALGORITHMS",
    "MeshError",
    "TriMesh",
    "mesh_network",
    "verify_mesh",
    "CleaningReport",
    "Network",
    "NetworkError",
    "box_array",
    "clean_network",
    "read_network_csv",
    "segments_array",
]
