-- The calibration body becomes a typed document (StoredVersion): its warnings, written before as
-- plain sentences, become {"code", "message"} objects. The code is recovered from the sentence
-- each warning kind always began with (or contained); a sentence of no known kind gets a null
-- code, so reading that version fails loudly instead of guessing. Every other member already had
-- its typed shape (`diagnostics` did not exist: absent, read as null). Numbers are copied as their text, so values read back bit for bit.
UPDATE calibrations
SET body = json_set(
    body,
    '$.warnings',
    -- json(): a subquery's result loses its JSON subtype, so it must be re-tagged as JSON.
    json((
        SELECT json_group_array(json_object(
            'code',
            CASE
                WHEN w.value LIKE 'ill-conditioned information matrix%' THEN 'ill_conditioned'
                WHEN w.value LIKE '% is not significant: %' THEN 'not_significant'
                WHEN w.value LIKE 'only % samples for % parameters%' THEN 'few_samples'
                WHEN w.value LIKE 'I+D is close to singular%' THEN 'nearly_singular_correction'
                WHEN w.value LIKE 'centered step degenerate%' THEN 'centered_degenerate'
                WHEN w.value LIKE 'poor fit:%' THEN 'poor_fit'
                WHEN w.value LIKE 'field directions confined%' THEN 'narrow_coverage'
                WHEN w.value LIKE '% samples rejected as outliers%' THEN 'many_rejected'
                WHEN w.value LIKE 'outlier rejection did not settle%' THEN 'rejection_unsettled'
            END,
            'message', w.value
        ))
        FROM json_each(calibrations.body, '$.warnings') AS w
    ))
)
WHERE json_type(body, '$.warnings[0]') = 'text';
