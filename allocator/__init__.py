"""Centralized simplex-policy Soft Actor-Critic allocator for UAV fleets."""
