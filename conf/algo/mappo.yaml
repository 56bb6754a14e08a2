# MAPPO (its reference implementation, with the authors' settings: authors_code_facts.md).
name: mappo
