"""The sentence-transformers pipeline of a BERT sentence encoder (all-MiniLM-L6-v2) in plain torch.

A model folder as sentence-transformers saves it (``config.json``, ``model.safetensors``,
``tokenizer.json``, ``sentence_bert_config.json``, ``1_Pooling/config.json``): the `tokenizers`
tokenizer, the BERT encoder (post-norm layers, exact GELU), the mean over the attended tokens and
L2 normalisation.  It gives sentence-transformers' embeddings to float rounding
(``test/models/test_minilm.py``) without importing sentence-transformers and transformers, which
take seconds of a node's start-up.
"""
from __future__ import annotations

import json
import os
from typing import List

import torch
import torch.nn.functional as F

__all__ = ["SentenceBert"]


class SentenceBert:
    """``encode(texts) -> (B, dim)`` float32, L2-normalised, of the model in folder ``path``, run on
    ``device``."""

    def __init__(self, path: str, device: str = "cpu"):
        from safetensors.torch import load_file
        from tokenizers import Tokenizer

        def read(name):
            with open(os.path.join(path, name)) as f:
                return json.load(f)

        cfg, st = read("config.json"), read("sentence_bert_config.json")
        modules = [m["type"].rsplit(".", 1)[-1] for m in read("modules.json")]
        if modules != ["Transformer", "Pooling", "Normalize"]:
            raise ValueError(f"{path}: modules {modules}, not Transformer, Pooling, Normalize")
        pooling = read(os.path.join("1_Pooling", "config.json"))
        if cfg.get("model_type") != "bert" or cfg.get("hidden_act") != "gelu" or \
                cfg.get("position_embedding_type", "absolute") != "absolute":
            raise ValueError(f"{path}: not a BERT encoder with GELU and absolute positions")
        if not pooling.get("pooling_mode_mean_tokens") or any(
                pooling.get(k) for k in ("pooling_mode_cls_token", "pooling_mode_max_tokens",
                                         "pooling_mode_mean_sqrt_len_tokens")):
            raise ValueError(f"{path}: only mean pooling is supported")
        self.dim, self.heads, self.layers = int(cfg["hidden_size"]), int(cfg["num_attention_heads"]), \
            int(cfg["num_hidden_layers"])
        self.eps = float(cfg["layer_norm_eps"])
        self.tokenizer = Tokenizer.from_file(os.path.join(path, "tokenizer.json"))
        self.tokenizer.no_padding()  # the file's fixed padding: sentence-transformers pads to the longest
        self.tokenizer.enable_truncation(int(st["max_seq_length"]))
        self.tokenizer.enable_padding(pad_id=int(cfg.get("pad_token_id", 0)), pad_token="[PAD]")
        self.device = torch.device(device)
        self.w = load_file(os.path.join(path, "model.safetensors"), device=str(self.device))

    def _norm(self, x, name):
        return F.layer_norm(x, (self.dim,), self.w[name + ".weight"], self.w[name + ".bias"], self.eps)

    def _linear(self, x, name):
        return F.linear(x, self.w[name + ".weight"], self.w[name + ".bias"])

    @torch.no_grad()
    def encode(self, texts: List[str]) -> torch.Tensor:
        enc = self.tokenizer.encode_batch(list(texts))
        ids, mask, types = (torch.tensor(rows, device=self.device) for rows in
                            ([e.ids for e in enc], [e.attention_mask for e in enc], [e.type_ids for e in enc]))
        b, n = ids.shape
        w = self.w
        x = w["embeddings.word_embeddings.weight"][ids] + w["embeddings.position_embeddings.weight"][:n] + \
            w["embeddings.token_type_embeddings.weight"][types]
        x = self._norm(x, "embeddings.LayerNorm")
        attend = mask.bool()[:, None, None, :]
        for i in range(self.layers):
            p = f"encoder.layer.{i}."
            q, k, v = (self._linear(x, p + "attention.self." + m).view(b, n, self.heads, -1).transpose(1, 2)
                       for m in ("query", "key", "value"))
            a = F.scaled_dot_product_attention(q, k, v, attn_mask=attend).transpose(1, 2).reshape(b, n, self.dim)
            x = self._norm(x + self._linear(a, p + "attention.output.dense"), p + "attention.output.LayerNorm")
            h = F.gelu(self._linear(x, p + "intermediate.dense"))
            x = self._norm(x + self._linear(h, p + "output.dense"), p + "output.LayerNorm")
        m = mask[..., None].to(x.dtype)
        return F.normalize((x * m).sum(1) / m.sum(1).clamp(min=1e-9), dim=-1)
