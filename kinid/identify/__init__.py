"""The identification pipeline: config, run state, stages, and the pieces they use."""
