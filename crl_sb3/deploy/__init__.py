"""Deploy a fixed CRL policy as a dialogue agent (paper: "Clinically-Aligned Dialogue Generation
via LLM-CRL Integration"): a policy table, a system prompt that embeds it, a per-turn agent, an
offline backend and an OpenAI-compatible one, and transcripts."""
