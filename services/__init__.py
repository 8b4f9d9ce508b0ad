"""bodycast services: each folder is one independently run process (same name as its command)."""
